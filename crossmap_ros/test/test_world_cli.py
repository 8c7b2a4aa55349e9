"""`crossmap world` sub-commands: stats, geometry-features, and make/show without the generator."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from crossmap_ros.cli import main
from crossmap_ros.world.features import read_tsv
from crossmap_ros.world.geometry_features import GEOMETRY_FEATURE_DIM
from crossmap_ros.world.graph import write_connectivity
from crossmap_ros.world.r2r import Episode, save_r2r


def _data(root: Path) -> tuple[Path, Path]:
    positions = {"a": (0, 0, 1.5), "b": (0, 2, 1.5), "c": (2, 2, 1.5)}
    conn, r2r = root / "connectivity", root / "r2r"
    write_connectivity(conn / "h0_connectivity.json", positions, {v: 1.5 for v in positions}, [("a", "b"), ("b", "c")])
    save_r2r(r2r / "R2R_train.json", [Episode(1, "h0", ["a", "b", "c"], 0.0, 4.0, ["Walk ahead, then turn right.", "go to c"])])
    return conn, r2r


def test_stats_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    conn, r2r = _data(tmp_path)
    assert main(["world", "stats", "--connectivity", str(conn), "--r2r", str(r2r)]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["houses"] == 1 and stats["viewpoints"] == 3 and stats["edges"] == 2
    assert stats["edge_length_m"]["mean"] == pytest.approx(2.0)
    train = stats["splits"]["train"]
    assert train["instructions"] == 2 and train["path_edges"]["mean"] == 2
    assert train["words_per_instruction"]["mean"] == pytest.approx(4.0)  # 5 and 3 words
    assert stats["vocabulary"] == 8  # walk ahead then turn right go to c


def test_geometry_features_command(tmp_path: Path) -> None:
    conn, _ = _data(tmp_path)
    out = tmp_path / "geo.tsv"
    assert main(["world", "geometry-features", "--connectivity", str(conn), "--out", str(out), "--quiet"]) == 0
    store = read_tsv(out)
    assert len(store) == 3 and store.feature_dim == GEOMETRY_FEATURE_DIM


def test_errors_are_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["world", "stats", "--connectivity", str(tmp_path / "none")]) == 2
    assert "--connectivity needs --r2r" in capsys.readouterr().err
    assert main(["world", "stats", "--world", str(tmp_path)]) == 2
    assert "no world.json" in capsys.readouterr().err


def test_make_and_show_a_tiny_world(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    world = tmp_path / "w"
    assert main(["world", "make", "--out", str(world), "--seed", "3", "--houses", "3"]) == 0
    meta = json.loads((world / "world.json").read_text())
    assert meta["seed"] == 3
    episodes = json.loads((world / "r2r" / "R2R_val_unseen.json").read_text())
    episode = episodes[0]
    png = tmp_path / "house.png"
    args = ["world", "show", "--world", str(world), "--scan", episode["scan"], "--out", str(png),
            "--path-id", str(episode["path_id"])]
    assert main(args) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(args[:-1] + ["no-such-path"]) == 2
    assert "no path_id 'no-such-path'" in capsys.readouterr().err
