"""The project's shared utilities, below every room: the input error every module raises
(`errors`), atomic output files and the JSON serializer (`outputs`), TOML reading and
writing (`tomlfile`), where the shared rig data lives (`paths`).  They know nothing of the rig."""
