"""``assistlab device``: bad input is one line and exit 2, before anything is written."""

from __future__ import annotations

import socket

from assistlab.trials.cli.main import main


def one_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_a_bad_device_address_is_named(tmp_path, capsys):
    for bad in ("tcp://127.0.0.1:5000", "udp://127.0.0.1", "udp://127.0.0.1:99999", "udp://:5"):
        assert main(["device", "trial", "--device", bad, "--out", str(tmp_path / "o")]) == 2
        assert f"got '{bad}'" in one_line(capsys)
    assert not (tmp_path / "o").exists()


def test_no_device_answering_is_one_line(tmp_path, capsys):
    port = free_udp_port()
    assert main(["device", "trial", "--device", f"udp://127.0.0.1:{port}", "--wait", "0.3",
                 "--out", str(tmp_path / "o")]) == 2
    assert one_line(capsys) == f"assistlab device: no device answers at udp://127.0.0.1:{port} (waited 0.3 s)"
    assert not (tmp_path / "o").exists()


def test_emulate_refuses_a_port_in_use_and_an_unknown_person(capsys):
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    try:
        assert main(["device", "emulate", "--port", str(taken.getsockname()[1])]) == 2
        assert "cannot bind udp://127.0.0.1:" in one_line(capsys)
    finally:
        taken.close()
    assert main(["device", "emulate", "--human", "leadr"]) == 2
    assert "unknown human profile 'leadr'" in one_line(capsys)
    assert main(["device", "emulate", "--port", "70000"]) == 2
    assert "--port must be 0-65535" in one_line(capsys)


def test_force_limit_and_rate_must_be_positive(capsys):
    assert main(["device", "emulate", "--force-max", "-3"]) == 2
    assert "--force-max: must be a positive number of N, got '-3'" in one_line(capsys)
    assert main(["device", "trial", "--device", "udp://127.0.0.1:9", "--rate", "0"]) == 2
    assert "--rate: must be a positive number of Hz, got '0'" in one_line(capsys)
