"""The run-directory marker ``status.json``: moved to ``dem.runstatus``."""
from dem.runstatus import FORMAT, NAME, RUN_FILES, STATES, VERSION, foreign_entries, read, record, write  # noqa: F401
