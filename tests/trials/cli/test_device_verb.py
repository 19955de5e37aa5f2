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
    assert one_line(capsys) == (f"assistlab device: no device answers at udp://127.0.0.1:{port} (waited 0.3 s; "
                                "a device with a key drops an unauthenticated hello)")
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


def test_emulate_refuses_an_existing_file_as_its_log_folder(tmp_path, capsys):
    log = tmp_path / "device.log"
    log.write_text("earlier notes\n")
    assert main(["device", "emulate", "--log", str(log), "--sessions", "1"]) == 2
    assert one_line(capsys) == (f"assistlab device: --log {log}: an existing file; --log names a folder for the "
                                "session logs")
    assert log.read_text() == "earlier notes\n" and sorted(p.name for p in tmp_path.iterdir()) == ["device.log"]


def key_file(path, mode=0o600, size=32):
    path.write_bytes(bytes(range(size)))
    path.chmod(mode)
    return path


def test_a_key_readable_by_others_or_too_short_is_refused(tmp_path, capsys):
    for mode, size, words in ((0o644, 32, "permissions 0644, must be readable by its owner only (chmod 600)"),
                              (0o640, 32, "permissions 0640"), (0o600, 16, "16 bytes, needs at least 32")):
        key = key_file(tmp_path / f"k{mode:o}{size}", mode, size)
        assert main(["device", "emulate", "--key", str(key), "--sessions", "1"]) == 2
        assert words in one_line(capsys)
        assert main(["device", "trial", "--device", "udp://127.0.0.1:9", "--key", str(key),
                     "--out", str(tmp_path / "o")]) == 2
        assert words in one_line(capsys)
    assert main(["device", "trial", "--device", "udp://127.0.0.1:9", "--key", str(tmp_path / "none"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "No such file" in one_line(capsys)
    assert not (tmp_path / "o").exists()


def test_unauthenticated_links_are_loopback_only(tmp_path, capsys):
    assert main(["device", "emulate", "--host", "0.0.0.0", "--sessions", "1"]) == 2
    assert one_line(capsys) == ("assistlab device: device address 0.0.0.0 is not a loopback address: the link needs "
                                "--key FILE (a pre-shared key; unauthenticated only on 127.0.0.0/8)")
    assert main(["device", "trial", "--device", "udp://192.168.1.20:9870", "--out", str(tmp_path / "o")]) == 2
    assert "device 192.168.1.20 is not a loopback address: the link needs --key FILE" in one_line(capsys)
    assert not (tmp_path / "o").exists()


def test_keygen_writes_a_private_key_once(tmp_path, capsys):
    path = tmp_path / "lab.key"
    assert main(["device", "keygen", str(path)]) == 0
    assert (path.stat().st_mode & 0o777) == 0o600 and len(path.read_bytes()) == 32
    key = path.read_bytes()
    assert main(["device", "keygen", str(path)]) == 2
    assert "exists already (a key is never overwritten)" in one_line(capsys)
    assert path.read_bytes() == key


def test_controller_params_are_merged_and_checked_before_any_connection(tmp_path, capsys):
    """--controller-param reaches the plugin (an unknown key is the plugin's one line) and may not repeat an option."""
    port = free_udp_port()
    base = ["device", "trial", "--device", f"udp://127.0.0.1:{port}", "--wait", "0.3", "--out", str(tmp_path / "o")]
    assert main(base + ["--controller", "adaptive-risk", "--controller-param", "seekin=0.5"]) == 2
    assert "adaptive-risk" in (line := one_line(capsys)) and "seekin" in line
    assert main(base + ["--controller", "b", "--phase", "hmm", "--controller-param", "phase=path"]) == 2
    assert "repeats a value" in one_line(capsys)
    assert not (tmp_path / "o").exists()
