"""Where the project is and which version it is: what the FMU cache and the command line need
without the build machinery (fmu_framework/build.py, whose imports cost a command 0.3 s)."""
import importlib.metadata
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parent.parent
#: the FMI versions the project's FMUs are built for (build.VERSIONS renders each)
FMI_VERSIONS = ("2", "3")


def project_version():
    """The installed project's version, written into every modelDescription."""
    try:
        return importlib.metadata.version("gantry-crane-fmus")
    except importlib.metadata.PackageNotFoundError:
        return "0.0.0+source"
