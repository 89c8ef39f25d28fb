"""Tuning: the paper's TCACS optimizer and the weights search it drives on the twin."""
