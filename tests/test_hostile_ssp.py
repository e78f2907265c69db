"""Files from someone else are data (issue 40): an SSP system, and the FMUs it brings, writes only
where the user says, reads only what it brings, is parsed without entities, is read in time
linear in its size and expands only within the limits. Every refusal is exit status 2 and one
line on stderr; each hostile file is made here from the project's own export."""
import json
import struct
import time
import zipfile
import zlib
from pathlib import Path

import pytest

from cosim import ssp
from cosim_helpers import E1_BODY, cosim, write_scenario

MARKER = "MARKER-OUTSIDE-THE-ARCHIVE"
CONSTANT = '"x_d": {"kind": "constant", "value": 0.6, "targets": ["controller.x_d"], "carried": "parameter binding"}'


@pytest.fixture(scope="module")
def exported(fmus, tmp_path_factory):
    """(the scenario file, its .ssp export): the scenario's name, e1-hostile, is not an SSP
    identifier, so the annotation's 'names' map holds it."""
    folder = tmp_path_factory.mktemp("hostile")
    scenario_file = write_scenario(folder / "e1-hostile.toml", fmus, E1_BODY)
    done = cosim("export-ssp", scenario_file, folder / "e1.ssp")
    assert done.returncode == 0, done.stderr
    return scenario_file, folder / "e1.ssp"


def crafted(source, target, replace=(), members=()):
    """A copy of the archive ``source`` with its SSD's texts replaced ((old, new) pairs) and
    ``members`` ((name, bytes)) added."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as new:
        for info in old.infolist():
            data = old.read(info)
            if info.filename == "SystemStructure.ssd":
                text = data.decode()
                for before, after in replace:
                    assert before in text, before
                    text = text.replace(before, after)
                data = text.encode()
            new.writestr(info.filename, data)
        for name, data in members:
            new.writestr(name, data)
    return target


def refused(done, *texts):
    """The run was refused: exit status 2, one line on stderr naming ``texts``, no traceback."""
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith("crane-cosim: ") and "Traceback" not in done.stderr, done.stderr
    for text in texts:
        assert text in lines[0], lines[0]
    return lines[0]


def run(system, *args, cwd=None, env=None):
    return cosim("run", "--no-plot", "--system", system, "--stop-time", "0.05", *args, cwd=cwd, env=env)


# --- 1: a name from a file is one folder name ------------------------------------------------
@pytest.mark.parametrize("edit", ["absolute", "names-climb", "slash", "dot-dot", "escape"])
def test_a_system_name_that_is_not_one_folder_name_writes_nothing(exported, tmp_path, edit):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "metrics.json").write_text("precious")
    names = '"names": {"e1_hostile": "e1-hostile"}'
    replace = {"absolute": [('name="e1_hostile" description', f'name="{victim}" description'), (names, '"names": {}')],
               "names-climb": [(names, '"names": {"e1_hostile": "../../victim"}')],
               "slash": [(names, '"names": {"e1_hostile": "a/b"}')],
               "dot-dot": [(names, '"names": {"e1_hostile": ".."}')],
               "escape": [(names, '"names": {"e1_hostile": "e1\\u001b]0;owned\\u0007"}')]}[edit]
    system = crafted(exported[1], tmp_path / "named.ssp", replace)
    work = tmp_path / "work" / "deeper"
    work.mkdir(parents=True)
    line = refused(run(system, cwd=work), str(system), "cannot be the name of a results folder", "give --out")
    assert "\x1b" not in line and "\x07" not in line
    assert [p.name for p in victim.iterdir()] == ["metrics.json"] and (victim / "metrics.json").read_text() == "precious"
    assert not (work / "results").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["named.ssp", "victim", "work"]
    # the same file runs where the user says
    done = run(system, "--out", tmp_path / "chosen", cwd=work)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "chosen" / "results.csv").is_file()


# --- 2: an SSP reads only what it brings --------------------------------------------------------
def _climb(path):
    """A relative name that climbs from any extraction folder to ``path``."""
    return "../" * 30 + str(path).lstrip("/")


@pytest.mark.parametrize("edit", ["csv-absolute", "csv-climbing", "fmu-climbing", "fmu-absolute", "ssv-climbing"])
def test_an_ssp_reads_no_file_outside_itself(exported, fmus, tmp_path, edit):
    outside = tmp_path / "outside.csv"
    outside.write_text(f"time,x_d\n0,0.123456789\n100,0.123456789\n# {MARKER}\n")
    plant = '<ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="resources/CranePlant.fmu">'
    csv = '"x_d": {"kind": "csv", "file": "%s", "column": "x_d", "targets": ["controller.x_d"]}'
    replace = {"csv-absolute": [(CONSTANT, csv % outside)],
               "csv-climbing": [(CONSTANT, csv % _climb(outside))],
               "fmu-climbing": [(plant, plant.replace("resources/CranePlant.fmu", _climb(fmus["CranePlant"])))],
               "fmu-absolute": [(plant, plant.replace("resources/CranePlant.fmu", str(fmus["CranePlant"])))],
               "ssv-climbing": [("<ssd:ParameterBindings>", f'<ssd:ParameterBindings><ssd:ParameterBinding '
                                 f'source="{_climb(outside)}"/>', )]}[edit]
    system = crafted(exported[1], tmp_path / "reads.ssp", replace)
    done = run(system, "--out", tmp_path / "out")
    line = refused(done, str(system), "absolute path" if "absolute" in edit else "climbs out of the folder of the SSD")
    assert MARKER not in done.stdout + done.stderr and "0.123456789" not in line
    assert not (tmp_path / "out").exists()


def test_a_loose_ssd_reads_no_csv_through_a_symbolic_link_out_of_its_folder(exported, tmp_path):
    scenario_file, _ = exported
    folder = tmp_path / "system"
    assert cosim("export-ssp", scenario_file, folder / "e1.ssd").returncode == 0
    outside = tmp_path / "outside.csv"
    outside.write_text(f"time,x_d\n0,0.123456789\n100,0.123456789\n# {MARKER}\n")
    (folder / "x_d.csv").symlink_to(outside)
    text = (folder / "e1.ssd").read_text()
    (folder / "e1.ssd").write_text(text.replace(CONSTANT, '"x_d": {"kind": "csv", "file": "x_d.csv", "column": '
                                                          '"x_d", "targets": ["controller.x_d"]}'))
    done = run(folder / "e1.ssd", "--out", tmp_path / "out")
    refused(done, "x_d.csv", "climbs out of the folder of the SSD (symbolic links followed)")
    assert MARKER not in done.stdout + done.stderr and not (tmp_path / "out").exists()
    # a CSV the folder holds is read
    (folder / "x_d.csv").unlink()
    (folder / "x_d.csv").write_text("time,x_d\n0,0.25\n100,0.25\n")
    done = run(folder / "e1.ssd", "--out", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    assert ",0.25\n" in (tmp_path / "out" / "results.csv").read_text()


# --- 3: every XML document is parsed without entities, FMU folders included ------------------
def test_an_fmu_folder_whose_model_description_loads_a_dtd_is_refused_unread(exported, fmus, tmp_path):
    scenario_file, _ = exported
    secret = tmp_path / "secret.txt"
    secret.write_text(MARKER)
    (tmp_path / "ext.dtd").write_text(f'<!ENTITY % file SYSTEM "file://{secret}">\n'
                                      "<!ENTITY % def \"<!ENTITY e '%file;'>\">\n%def;\n")
    folder = tmp_path / "plant"
    with zipfile.ZipFile(fmus["CranePlant"]) as archive:
        archive.extractall(folder)
    declaration, body = (folder / "modelDescription.xml").read_text().split("?>", 1)
    # the file's content as the FMI version, where fmpy's message would show it (lxml 4.9 did)
    body = body.replace('fmiVersion="2.0"', 'fmiVersion="&e;"', 1)
    doctype = f'<!DOCTYPE fmiModelDescription [<!ENTITY % ext SYSTEM "file://{tmp_path / "ext.dtd"}"> %ext;]>'
    (folder / "modelDescription.xml").write_text(f"{declaration}?>{doctype}{body}")
    assert cosim("export-ssp", scenario_file, tmp_path / "e1.ssd").returncode == 0
    text = (tmp_path / "e1.ssd").read_text()
    plant = f'source="{Path(fmus["CranePlant"]).resolve()}"'
    assert plant in text
    (tmp_path / "e1.ssd").write_text(text.replace(plant, f'source="{folder}"'))
    done = run(tmp_path / "e1.ssd", "--out", tmp_path / "out")
    refused(done, f"component 'plant': {folder}: modelDescription.xml: document type declarations and entities are "
                  "refused")
    assert MARKER not in done.stdout + done.stderr


# --- 4: bindings take linear time ----------------------------------------------------------------
def _bound(exported, path, count):
    """The export with ``count`` system connectors, each bound by the system and connected to a
    system output, and one more bound to the plant's parameter m (1.25 kg)."""
    connectors = "".join(f'<ssd:Connector name="p{i}" kind="input"><ssc:Real/></ssd:Connector>'
                         f'<ssd:Connector name="o{i}" kind="output"><ssc:Real/></ssd:Connector>' for i in range(count))
    values = "".join(f'<ssv:Parameter name="p{i}"><ssv:Real value="{i}"/></ssv:Parameter>' for i in range(count))
    connections = "".join(f'<ssd:Connection startConnector="p{i}" endConnector="o{i}"/>' for i in range(count))
    return crafted(exported[1], path, [
        ('<ssd:System name="e1_hostile">', '<ssd:System name="e1_hostile"><ssd:Connectors>' + connectors +
         '<ssd:Connector name="mass" kind="parameter"><ssc:Real/></ssd:Connector></ssd:Connectors>'
         '<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" '
         'name="s"><ssv:Parameters>' + values + '<ssv:Parameter name="mass"><ssv:Real value="1.25"/></ssv:Parameter>'
         '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>'),
        ('<ssd:Connector name="F_a" kind="input">', '<ssd:Connector name="m" kind="parameter"><ssc:Real/>'
         '</ssd:Connector><ssd:Connector name="F_a" kind="input">'),
        ("<ssd:Connections>", '<ssd:Connections>' + connections +
         '<ssd:Connection startConnector="mass" endElement="plant" endConnector="m"/>')])


def test_system_bindings_are_read_in_linear_time(exported, tmp_path):
    """4x the bindings may take at most 8x the CPU time (it took 22x: 0.8 s for 1000, 17.8 s for
    4000); process time, the best of 3, so that a busy machine does not fail it."""
    small, large = _bound(exported, tmp_path / "small.ssp", 2000), _bound(exported, tmp_path / "large.ssp", 8000)

    def cpu(path):
        best = float("inf")
        for _ in range(3):
            start = time.process_time()
            ssp.read(path)
            best = min(best, time.process_time() - start)
        return best
    ratio = cpu(large) / cpu(small)
    assert ratio < 8, ratio
    # what the bindings say arrives: the one bound through a connector to the plant's m
    done = run(large, "--out", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "out" / "run.json").read_text())["components"]["plant"]["parameters"]["m"] == 1.25


# --- 5: archives expand within the limits, their members' data their own -----------------------
def overlapping_members(count, size, at):
    """Members (local headers and data, from byte ``at`` of the file) and their central directory
    entries, of ``count`` members each of which expands to ``size`` zero bytes and the headers of
    the members after it: every member's deflate data quotes the next member's local header in a
    stored block and then goes on into it, so that all share one compressed kernel ("a better zip
    bomb", D. Fifield, 2019)."""
    compressor = zlib.compressobj(9, zlib.DEFLATED, -15)
    kernel = compressor.compress(bytes(size)) + compressor.flush()
    names = [f"resources/pad/{i:04}.bin".encode() for i in range(count)]
    header_size = [30 + len(name) for name in names]
    headers, crcs, sizes, compressed = [None] * count, [0] * count, [0] * count, [0] * count
    for i in reversed(range(count)):  # each member's output holds the headers after it
        later = b"".join(headers[i + 1:])
        crcs[i] = zlib.crc32(bytes(size), zlib.crc32(later))
        sizes[i] = len(later) + size
        compressed[i] = sum(5 + header_size[j] for j in range(i + 1, count)) + len(kernel)
        headers[i] = struct.pack("<4sHHHHHIIIHH", b"PK\x03\x04", 20, 0, 8, 0, 0x21, crcs[i], compressed[i], sizes[i],
                                 len(names[i]), 0) + names[i]
    local, offsets = b"", []
    for i in range(count):
        offsets.append(at + len(local))
        local += headers[i]
        if i + 1 < count:  # a stored block, not the last, of the next header's bytes
            local += struct.pack("<BHH", 0, header_size[i + 1], 0xffff ^ header_size[i + 1])
    local += kernel
    central = [struct.pack("<4sHHHHHHIIIHHHHHII", b"PK\x01\x02", 20, 20, 0, 8, 0, 0x21, crcs[i], compressed[i],
                           sizes[i], len(names[i]), 0, 0, 0, 0, 0, offsets[i]) + names[i] for i in range(count)]
    return local, central


def with_members(source, target, local_of):
    """``source`` rewritten by hand, stored, with ``local_of(at)`` -> (bytes, central entries)
    appended: members zipfile would not write."""
    local, central = b"", []
    with zipfile.ZipFile(source) as archive:
        for info in archive.infolist():
            data, name = archive.read(info), info.filename.encode()
            crc = zlib.crc32(data)
            central.append(struct.pack("<4sHHHHHHIIIHHHHHII", b"PK\x01\x02", 20, 20, 0, 0, 0, 0x21, crc, len(data),
                                       len(data), len(name), 0, 0, 0, 0, 0, len(local)) + name)
            local += struct.pack("<4sHHHHHIIIHH", b"PK\x03\x04", 20, 0, 0, 0, 0x21, crc, len(data), len(data),
                                 len(name), 0) + name + data
    more, entries = local_of(len(local))
    local += more
    central += entries
    directory = b"".join(central)
    target.write_bytes(local + directory + struct.pack("<4sHHHHIIH", b"PK\x05\x06", 0, 0, len(central), len(central),
                                                       len(directory), len(local), 0))
    return target


def test_an_archive_of_overlapping_members_is_refused_before_it_expands(exported, tmp_path):
    bomb = with_members(exported[1], tmp_path / "bomb.ssp", lambda at: overlapping_members(200, 1 << 20, at))
    assert bomb.stat().st_size < exported[1].stat().st_size + 100_000
    with zipfile.ZipFile(bomb) as archive:  # zipfile itself reads it (Python 3.11.7): 200 MB
        assert sum(info.file_size for info in archive.infolist()) > 200e6
    refused(run(bomb, "--out", tmp_path / "out"), str(bomb), "member 'resources/pad/0000.bin' and member "
            "'resources/pad/0001.bin' overlap", "the archive is refused")
    assert not (tmp_path / "out").exists()


def test_a_central_directory_that_names_another_member_than_its_local_header_is_refused(exported, tmp_path):
    def renamed(at):
        local, central = overlapping_members(1, 10, at)
        return local, [central[0].replace(b"resources/pad/0000.bin", b"resources/pad/XXXX.bin")]
    archive = with_members(exported[1], tmp_path / "renamed.ssp", renamed)
    refused(run(archive, "--out", tmp_path / "out"), "member 'resources/pad/XXXX.bin': its local header names "
            "'resources/pad/0000.bin'; the central directory and the local headers must agree")


@pytest.mark.parametrize("limit, expected", [
    ("archive-members=2", ["{ssp}: 3 files in one archive exceed the limit archive-members = 2; if you trust the file, "
                           "raise it: crane-cosim --limit archive-members=N"]),
    ("archive-bytes=100000", ["{ssp} (as its members declare): ", "bytes extracted from one archive (an SSP or an FMU) "
                              "exceed the limit archive-bytes = 100,000"]),
    # the SSP's 3 members pass; its FMUs are archives too, the one of more members refused
    ("archive-members={fewer}", ["component '{more}': ", "resources/{fmu}: {count} files in one archive exceed the "
                                 "limit archive-members = {fewer}"]),
])
def test_an_archive_beyond_the_limits_is_refused(exported, fmus, tmp_path, limit, expected):
    counts = {}
    for component, model in (("plant", "CranePlant"), ("controller", "CraneController")):
        with zipfile.ZipFile(fmus[model]) as archive:
            counts[component] = (len(archive.namelist()), f"{model}.fmu")
    (fewer, _), (count, fmu) = sorted(counts.values())
    assert fewer < count
    values = dict(ssp=exported[1], fewer=fewer, count=count, fmu=fmu, more=next(c for c in counts if counts[c][0] == count))
    done = run(exported[1], "--out", tmp_path / "out", env={"CRANE_COSIM_LIMITS": limit.format(**values)})
    refused(done, *(text.format(**values) for text in expected))
    assert not (tmp_path / "out").exists()


# --- 6: the size of a system ----------------------------------------------------------------------
@pytest.mark.parametrize("limit, message", [
    ("components=1", "2 components of one system exceed the limit components = 1"),
    ("connections=5", "6 connections of one system (its bindings included) exceed the limit connections = 5"),
])
def test_a_system_beyond_the_limits_is_refused(exported, tmp_path, limit, message):
    scenario_file, system = exported
    line = refused(run(system, "--out", tmp_path / "out", env={"CRANE_COSIM_LIMITS": limit}), str(system), message)
    assert "crane-cosim --limit" in line
    if limit == "components=1":  # a scenario's too, named by its file
        done = cosim("run", "--no-plot", scenario_file, "--out", tmp_path / "out", env={"CRANE_COSIM_LIMITS": limit})
        refused(done, str(scenario_file), message)
    assert not (tmp_path / "out").exists()


def test_an_exported_csv_signal_travels_in_the_archive_and_is_read_there(fmus, tmp_path):
    table = tmp_path / "x_d.csv"
    table.write_text("time,x_d\n0,0.375\n100,0.375\n")
    body = E1_BODY.replace('kind = "constant"\nvalue = 0.6', f'kind = "csv"\nfile = "{table.name}"\ncolumn = "x_d"')
    scenario_file = write_scenario(tmp_path / "csv.toml", fmus, body)
    assert cosim("export-ssp", scenario_file, tmp_path / "csv.ssp").returncode == 0
    table.unlink()  # what runs is the archive's copy
    with zipfile.ZipFile(tmp_path / "csv.ssp") as archive:
        assert '"file": "resources/x_d.csv"' in archive.read("SystemStructure.ssd").decode()
    done = run(tmp_path / "csv.ssp", "--out", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    assert ",0.375\n" in (tmp_path / "out" / "results.csv").read_text()
