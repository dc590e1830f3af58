"""The command line: the argument layer shared by every ``tooluse-*`` command (:mod:`.args`)."""
