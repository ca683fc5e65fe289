"""Secrets and inputs under attack: a database password never shown or written, profile files and
flags quoted only as short escaped excerpts, profile files within limits."""

from __future__ import annotations

import pytest

from arssp_hil.cli import main
from arssp_hil.errors import ProfileError
from arssp_hil.profile import load_profile
from arssp_hil.password_mask import masked
from arssp_hil.results.url import parse_db, redact, shown

SHORT = ["run", "paper-sim", "--bare", "--quiet", "--controller", "pid", "--decoupling", "on",
         "--set", "protocols.paper-sim.duration_s=0.8", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.8]"]
SHADOW = "root:$6$s3cr3tSalt$HashOfTheRootPassword:19000:0:99999:7:::\ndaemon:*:19000:0:99999:7:::\n"


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("url, why", [
    ("postgresql://user:secretpw@127.0.0.1:99999/db", "port 99999 is not 1 … 65535"),
    ("postgresql://user:secretpw@127.0.0.1:abc/db", "port 'abc' is not a number"),
    ("postgresql://user:secretpw@[::1/db", "[ is not closed"),
    ("postgresql://user:secretpw@host", "names no database"),
    ("mysql://user:secretpw@host/db", "unknown database scheme 'mysql'"),
    ("postgresql://user:secret@pw@host:0/db", "port 0 is not"),
])
def test_a_bad_database_url_never_shows_its_password(tmp_path, capsys, url, why):
    out = tmp_path / "r"
    assert main([*SHORT, "--out", str(out), "--db", url]) == 2
    line = _one_line(capsys)
    assert why in line and "user:***@" in line
    assert "secret" not in line
    assert not out.exists()


def test_a_password_holding_at_signs_is_parsed_whole_and_masked():
    url = parse_db("postgresql://user:secret@pw@db.lab:5433/results")
    assert (url.username, url.password, url.host, url.port, url.database) == ("user", "secret@pw", "db.lab", 5433,
                                                                               "results")
    assert shown(url) == "postgresql://user:***@db.lab:5433/results"
    assert masked("postgresql://user:secret@pw@db.lab/results") == "postgresql://user:***@db.lab/results"
    assert masked("postgresql://user:a?b@c@/db?host=/run/pg") == "postgresql://user:***@/db?host=/run/pg"
    assert masked("postgresql://db.lab/results") == "postgresql://db.lab/results"
    assert redact('FATAL: bad password "secret@pw" (secret%40pw)', url) == 'FATAL: bad password "***" (***)'


def test_a_profile_password_is_masked_in_the_resolved_profile_and_every_message(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("ARSSP_HIL_DB", raising=False)
    profile = tmp_path / "lab.yaml"
    profile.write_text("extends: sim\nname: lab\nresults_db: postgresql://bench:secret@pw@127.0.0.1:1/results\n")
    out = tmp_path / "runs" / "r"
    assert main([*SHORT, "--profile", str(profile), "--out", str(out)]) in (0, 1)  # the database is a warning
    err = capsys.readouterr().err
    assert "secret" not in err and "bench:***@127.0.0.1:1/results" in err
    written = (out / "profile.yaml").read_text()
    assert "results_db: postgresql://bench:***@127.0.0.1:1/results" in written and "secret" not in written
    for path in out.rglob("*"):
        if path.is_file():
            assert b"secret" not in path.read_bytes(), path
    assert main(["profiles", "show", str(profile)]) == 0
    shown_profile = capsys.readouterr().out
    assert "bench:***@" in shown_profile and "secret" not in shown_profile


def test_extends_of_a_file_that_is_no_profile_never_echoes_its_lines(tmp_path, capsys):
    (tmp_path / "shadow").write_text(SHADOW)
    (tmp_path / "p.yaml").write_text(f"extends: {tmp_path / 'shadow'}\nname: x\n")
    assert main(["profiles", "validate", str(tmp_path / "p.yaml")]) == 2
    line = _one_line(capsys)
    assert "not a bench profile" in line
    shown_part = line.replace(str(tmp_path), "")
    assert "root" not in shown_part and "s3cr3t" not in shown_part and "daemon" not in shown_part


def test_a_long_dut_is_quoted_as_a_short_excerpt(tmp_path, capsys):
    assert main([*SHORT, "--out", str(tmp_path / "r"), "--dut", "S" * 10_000]) == 2
    line = _one_line(capsys)
    assert "--dut" in line and "10000 characters" in line and len(line) < 300


@pytest.mark.parametrize("text, words", [
    ("extends: sim\nname: a\nname: b\n", "key 'name' given twice (lines 2 and 3)"),
    ("extends: sim\nname: a\nsensors: {gyro_noise_rad_s: 1, gyro_noise_rad_s: 2}\n",
     "key 'gyro_noise_rad_s' given twice (lines 3 and 3)"),
    ("extends: sim\nname: a\ndescription: " + "d" * 10_001 + "\n", "description: a string of 10001 characters"),
    ("extends: sim\nname: a\nprotocols: {pointing-accuracy: {beta_deg: [" + ", ".join(["1"] * 10_001) + "]}}\n",
     "protocols.pointing-accuracy.beta_deg: a list of 10001 items"),
    ("extends: sim\nname: a\n" + "#" * (1 << 20) + "\n", "bytes, more than the 1048576 allowed"),
])
def test_a_profile_beyond_its_limits_is_refused_naming_what(tmp_path, text, words):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ProfileError) as caught:
        load_profile(str(path))
    (problem,) = caught.value.problems
    assert words in problem and len(problem) < 300


def test_a_profile_that_is_a_fifo_is_refused_without_blocking(tmp_path):
    import os

    os.mkfifo(tmp_path / "p.yaml")
    with pytest.raises(ProfileError, match="not a regular file"):
        load_profile(str(tmp_path / "p.yaml"))


def test_a_yaml_merge_key_is_not_a_duplicate(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("extends: sim\nname: a\nx: &m {gyro_noise_rad_s: 0.0, gyro_bias_rad_s: 0.0}\n")
    with pytest.raises(ProfileError, match="x: unknown key"):
        load_profile(str(path))
    path.write_text("extends: sim\nname: a\nsensors:\n  <<: {gyro_noise_rad_s: 0.0}\n  gyro_noise_rad_s: 1.0e-4\n")
    assert load_profile(str(path)).data["sensors"]["gyro_noise_rad_s"] == 1.0e-4


def test_an_extends_loop_names_every_file_of_it(tmp_path):
    (tmp_path / "a.yaml").write_text("extends: b.yaml\nname: a\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\nname: b\n")
    with pytest.raises(ProfileError) as caught:
        load_profile(str(tmp_path / "a.yaml"))
    assert caught.value.problems == [f"extends: {tmp_path / 'a.yaml'} extends {tmp_path / 'b.yaml'} extends "
                                     f"{tmp_path / 'a.yaml'} (a loop)"]
    (tmp_path / "c.yaml").write_text("extends: c.yaml\nname: c\n")
    with pytest.raises(ProfileError, match=r"c\.yaml extends .*c\.yaml \(a loop\)"):
        load_profile(str(tmp_path / "c.yaml"))


def test_a_profile_of_many_mistakes_prints_a_bounded_list(tmp_path, capsys):
    path = tmp_path / "p.yaml"
    path.write_text("extends: sim\nname: a\n" + "".join(f"typo{i}: 1\n" for i in range(500)))
    assert main(["profiles", "validate", str(path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 51 and lines[-1] == "arssp-hil: profile error: … and 450 more problems"


@pytest.mark.postgres
def test_a_password_of_url_characters_connects_unescaped_and_is_never_shown(pg_server, tmp_path, capsys):
    from arssp_hil.results.database import ResultsDB

    password = "se@cr:et/x?y"
    pg_server.sql("postgres", "DROP ROLE IF EXISTS atsign", f"CREATE ROLE atsign LOGIN SUPERUSER PASSWORD '{password}'")
    url = pg_server.url("atsign", password)
    parsed = parse_db(url)
    assert (parsed.username, parsed.password, parsed.database) == ("atsign", password, "arssp_test")
    with ResultsDB.open(parsed) as db:  # the server took the password
        assert db.name.startswith("postgresql://atsign:***@/arssp_test")
    pg_server.sql("postgres", "ALTER ROLE atsign PASSWORD 'another'")
    assert main(["runs", "list", "--db", url]) == 2  # refused now: the message names the database masked
    err = capsys.readouterr().err
    assert "atsign:***@" in err and "se@cr" not in err and "et/x" not in err
