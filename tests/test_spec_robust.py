"""The spec reader against hostile inputs: files that are not regular files or
are too large (symfdi._io), values of the wrong type read as absent, booleans
read as numbers, one-line messages (symfdi.errors)."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import pytest

from symfdi import _io
from symfdi.errors import SpecError, one_line
from symfdi.observers import _options
from symfdi.spec import spec_from_dict
from tests._cli import MATRICES, run, write

DC_MOTOR = Path(__file__).resolve().parents[1] / "design" / "dc_motor.toml"


def dc_motor_plant() -> dict:
    with open(DC_MOTOR, "rb") as fh:
        return tomllib.load(fh)["plant"]


# -- files -------------------------------------------------------------------
@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_a_device_is_refused_without_reading_it(capsys):
    code, _, err = run(["check", "/dev/zero"], capsys)
    assert code == 2 and "character device" in err and err.count("\n") == 1


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_is_refused_without_blocking(tmp_path, capsys):
    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)
    for command in ("check", "design", "simulate"):
        code, _, err = run([command, fifo], capsys)
        assert code == 2 and "FIFO" in err
    code, _, err = run(["check", tmp_path], capsys)
    assert code == 2 and "folder" in err


def test_a_spec_over_the_limit_is_refused(tmp_path, capsys):
    path = tmp_path / "big.toml"
    path.write_bytes(b"#" * (_io.MAX_INPUT_BYTES + 1))
    code, _, err = run(["check", path], capsys)
    assert code == 2 and "16 MiB" in err


def test_read_input_reads_a_regular_file_up_to_the_limit(tmp_path):
    path = tmp_path / "signal.csv"
    path.write_bytes(b"t,u\n0,1\n")
    assert _io.read_input(path, what="CSV file") == b"t,u\n0,1\n"
    with pytest.raises(SpecError, match="larger than") as info:
        _io.read_input(path, what="CSV file", key="scenario.inputs.u.file", limit=4)
    assert info.value.key == "scenario.inputs.u.file"
    with pytest.raises(SpecError, match="No such file"):
        _io.read_input(tmp_path / "missing.csv")


# -- types ---------------------------------------------------------------------
@pytest.mark.parametrize("key", ["operating_point", "initial_guess", "parameters",
                                 "definitions"])
@pytest.mark.parametrize("value", ["", False, 0, []])
def test_a_table_key_holding_no_table_is_refused(key, value):
    plant = dc_motor_plant()
    plant[key] = value
    with pytest.raises(SpecError, match="must be a table") as info:
        spec_from_dict({"plant": plant})
    assert info.value.key == f"plant.{key}"


MATRIX_PLANT = tomllib.loads(MATRICES)["plant"]


@pytest.mark.parametrize("R", [[True], [[True]], True])
def test_a_boolean_is_never_a_number_in_an_observer_matrix(R):
    spec = spec_from_dict({"plant": MATRIX_PLANT,
                           "observers": {"k": {"kind": "kalman", "R": R}}})
    from symfdi.pipeline import check_all

    with pytest.raises(SpecError, match="must be a number"):
        check_all(spec)


def test_number_array_refuses_booleans_strings_and_ragged_rows():
    assert _options.number_array([[1, 2.5]], "M").tolist() == [[1.0, 2.5]]
    for bad in ([True, 0.01], [["1"]], [[1.0], [1.0, 2.0]], [10 ** 400]):
        with pytest.raises(SpecError):
            _options.number_array(bad, "M")


# -- messages --------------------------------------------------------------------
def test_messages_are_one_line_whatever_the_solver_wrote():
    err = SpecError("failed:\nThe n-th order system\n   is singular", file="s.toml",
                    key="observers.a\nb")
    assert str(err) == "s.toml: observers.a\\nb: failed: The n-th order system is singular"
    assert one_line("a\x1bb\r\nc") == "a\\x1bb c"


def test_a_raw_newline_in_a_toml_key_gives_one_line(tmp_path, capsys):
    path = write(tmp_path, MATRICES + '"bad\\nkey" = 1\n')
    code, _, err = run(["check", path], capsys)
    assert code == 2 and err.count("\n") == 1 and "bad\\nkey" in err
