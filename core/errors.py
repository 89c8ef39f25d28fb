"""Exceptions that cross the package boundary.

`InputError` is bad input from a user (exit status 2 at the CLI); `DivergenceError`
is a simulation that left the physically meaningful region (NaN, MuJoCo warning,
angle beyond limits).  Both carry one line meant for a human.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input: a file, field or option with an unexpected value.

    Args:
        where: the file, option or field at fault (e.g. ``"scenarios/x.toml: duration_s"``).
        expected: what was expected.
        found: what was found.
    """

    def __init__(self, where: str, expected: str, found: object = None) -> None:
        self.where = where
        self.expected = expected
        self.found = found
        msg = f"{where}: expected {expected}"
        if found is not None:
            msg += f", found {found!r}"
        super().__init__(msg)


class UnknownKey(InputError):
    """A key that a file's table does not have: names it, the keys it has, and the nearest one.

    Args:
        where: the key's place (e.g. ``"manifest.toml: log[3].fiel"``).
        key: the key found.
        known: the keys the table has.
        what: what a key there is (e.g. "a rig parameter").
    """

    def __init__(self, where: str, key: str, known, what: str = "a known key") -> None:
        import difflib

        known = sorted(known)
        near = difflib.get_close_matches(str(key), known, n=1)
        super().__init__(where, f"{what} ({', '.join(known)}{f'; the nearest is {near[0]}' if near else ''})", str(key))


class RunFailure(RuntimeError):
    """A part a run depends on failed while it ran (an exported chain's harness that stopped,
    a firmware that did not start or answer): the CLI prints it as one line and exits 1.

    Args:
        part: what failed (e.g. "pil", "sil").
        what: what happened, with what the part said last.
    """

    def __init__(self, part: str, what: str) -> None:
        self.part = part
        self.what = " ".join(what.split())  # one line, whatever the harness printed
        super().__init__(f"{part}: {self.what}")


class DivergenceError(RuntimeError):
    """A run that diverged.

    Args:
        t_s: simulated time of the first offending sample [s].
        reason: which quantity failed and how.
    """

    def __init__(self, t_s: float, reason: str) -> None:
        self.t_s = float(t_s)
        self.reason = reason
        super().__init__(f"diverged at t = {t_s:.3f} s: {reason}")
