"""The native status layer: both platforms' binaries export the FMI 2.0 co-simulation API, and
the layer forwards the model's log as the importer asked for it."""
import ctypes
import zipfile

import pefile
import pytest

from fmi_instance import ERROR, OK, Instance

FMI2_CO_SIMULATION = (
    "GetTypesPlatform GetVersion SetDebugLogging Instantiate FreeInstance SetupExperiment "
    "EnterInitializationMode ExitInitializationMode Terminate Reset GetReal GetInteger GetBoolean GetString "
    "SetReal SetInteger SetBoolean SetString GetFMUstate SetFMUstate FreeFMUstate SerializedFMUstateSize "
    "SerializeFMUstate DeSerializeFMUstate GetDirectionalDerivative SetRealInputDerivatives "
    "GetRealOutputDerivatives DoStep CancelStep GetStatus GetRealStatus GetIntegerStatus GetBooleanStatus "
    "GetStringStatus").split()
#: beside the FMI functions, the entry a worker process of the separate-process mode runs
SERVE = "gantryCraneFmusServe"


@pytest.mark.parametrize("model", ["CranePlant", "CraneController", "EnergyController"])
def test_win64_binary_exports_every_function(fmus, model):
    with zipfile.ZipFile(fmus[model]) as archive:
        layer = pefile.PE(data=archive.read(f"binaries/win64/{model}.dll"))
        inner = archive.read("binaries/win64/pythonfmu-export.dll")
    assert layer.FILE_HEADER.Machine == pefile.MACHINE_TYPE["IMAGE_FILE_MACHINE_AMD64"]
    exported = {symbol.name.decode() for symbol in layer.DIRECTORY_ENTRY_EXPORT.symbols}
    assert exported == {f"fmi2{name}" for name in FMI2_CO_SIMULATION} | {SERVE}
    assert inner[:2] == b"MZ"
    # the layer finds pythonfmu's library by this name beside itself
    assert "pythonfmu-export.dll".encode("utf-16-le") in layer.__data__


def test_win64_worker_program_is_a_windows_program_that_needs_no_python(fmus):
    """The separate-process mode's worker for Windows (cross-compiled; not run here)."""
    with zipfile.ZipFile(fmus["CranePlant"]) as archive:
        worker = pefile.PE(data=archive.read("binaries/win64/gantry-crane-fmus-worker.exe"))
    assert worker.FILE_HEADER.Machine == pefile.MACHINE_TYPE["IMAGE_FILE_MACHINE_AMD64"]
    assert worker.is_exe() and not worker.is_dll()
    imported = {entry.dll.decode().lower() for entry in worker.DIRECTORY_ENTRY_IMPORT}
    assert imported <= {"kernel32.dll"} | {name for name in imported if name.startswith("api-ms-win-crt-")}


def test_win64_binary_finds_python_at_run_time(fmus):
    """The win64 layer links no Python: it imports only Windows' own libraries and finds
    python3.dll at run time (named folder, the build's install folder, PATH, the registry)."""
    with zipfile.ZipFile(fmus["CranePlant"]) as archive:
        layer = pefile.PE(data=archive.read("binaries/win64/CranePlant.dll"))
    imported = {entry.dll.decode().lower() for entry in layer.DIRECTORY_ENTRY_IMPORT}
    assert imported <= {"kernel32.dll", "advapi32.dll"} | {name for name in imported if name.startswith("api-ms-win-crt-")}
    assert not any("python" in name for name in imported)
    data = layer.__data__
    for wide in ("python3.dll", "python3%d.dll", "Software\\Python\\PythonCore\\3.%d\\InstallPath", "PATH"):
        assert wide.encode("utf-16-le") in data, wide
    assert b"GANTRY_CRANE_FMUS_PYTHON" in data and b"PYTHONHOME" in data


def test_linux64_binary_exports_every_function(fmus, tmp_path):
    with zipfile.ZipFile(fmus["CranePlant"]) as archive:
        archive.extract("binaries/linux64/CranePlant.so", tmp_path)
    library = ctypes.CDLL(str(tmp_path / "binaries/linux64/CranePlant.so"))
    for name in FMI2_CO_SIMULATION:
        assert getattr(library, f"fmi2{name}")
    library.fmi2GetVersion.restype = ctypes.c_char_p
    assert library.fmi2GetVersion() == b"2.0"


def test_debug_logging_categories_are_accepted_and_errors_still_pass(fmus):
    instance = Instance(fmus["CraneController"], logging_on=True)
    # with logging on, fmi2Instantiate says at info level which Python the FMU runs in
    assert [(status, category) for status, category, _ in instance.log] == [(OK, "logAll")]
    assert "runs in the Python already in this process: Python 3." in instance.log[0][2]
    instance.log.clear()
    assert instance.call("setDebugLogging", True, ["logStatusError"])[0] == OK
    assert instance.set(alpha=0.0) == ERROR
    assert [status for status, _, _ in instance.log] == [ERROR]
    assert instance.call("setDebugLogging", False, [])[0] == OK
    assert instance.set(alpha=-1.0) == ERROR
    assert len(instance.log) == 2
    instance.slave.freeInstance()
