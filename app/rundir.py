"""Run directories: moved to ``dem.rundir`` (protocols write them too, and never import app/)."""
from dem.rundir import (RunDirectory, Terminated, check_target, protected_reason,  # noqa: F401
                        sigterm_raises, summary, toml_ready, versions)
