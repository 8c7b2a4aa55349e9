"""`crossmap eval` end to end: a hand-made graph in tmp_path, error cases, and real R2R data."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from crossmap_ros.cli import main
from crossmap_ros.eval.nav_metrics import METRIC_KEYS
from crossmap_ros.world.graph import write_connectivity
from crossmap_ros.world.r2r import Episode, save_r2r

# A - B - C - D on the x axis (2 m apart) and E, 3 m off B; the episode goes A -> D.
POSITIONS = {"A": (0, 0, 1), "B": (2, 0, 1), "C": (4, 0, 1), "D": (6, 0, 1), "E": (2, 3, 1)}
EDGES = [("A", "B"), ("B", "C"), ("C", "D"), ("B", "E")]


def submission(entries: dict[str, list[str]]) -> list[dict[str, object]]:
    return [{"instr_id": i, "trajectory": [[vp, 0.0, 0.0] for vp in t]} for i, t in entries.items()]


@pytest.fixture()
def tiny(tmp_path: Path) -> dict[str, Path]:
    write_connectivity(tmp_path / "conn" / "tiny_connectivity.json", POSITIONS,
                       dict.fromkeys(POSITIONS, 1.5), EDGES)
    save_r2r(tmp_path / "R2R_tiny.json",
             [Episode(7, "tiny", ["A", "B", "C", "D"], 0.0, 6.0, ["walk to D", "go right to D"])])
    return {"conn": tmp_path / "conn", "split": tmp_path / "R2R_tiny.json", "root": tmp_path}


def run_eval(paths: dict[str, Path], entries: list[dict[str, object]],
             out: Path | None = None) -> int:
    trajectories = paths["root"] / "trajectories.json"
    trajectories.write_text(json.dumps(entries))
    argv = ["eval", "--connectivity", str(paths["conn"]), "--episodes", str(paths["split"]),
            "--trajectories", str(trajectories)]
    return main(argv + (["--out", str(out)] if out else []))


def test_tiny_graph_end_to_end(tiny: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    out = tiny["root"] / "report" / "eval.json"
    entries = submission({"7_0": ["A", "B", "C", "D"], "7_1": ["A", "A", "B", "E"]})
    assert run_eval(tiny, entries, out) == 0
    printed = json.loads(capsys.readouterr().out)
    assert set(printed) == {*METRIC_KEYS, "count"} and printed["count"] == 2
    assert printed["SR"] == 0.5 and printed["TL"] == pytest.approx((6 + 5) / 2)
    report = json.loads(out.read_text())
    assert report["aggregate"] == printed
    detour = report["episodes"][1]
    assert (detour["instr_id"], detour["path_id"], detour["scan"]) == ("7_1", 7, "tiny")
    # E -> D is E-B (3 m) then B-C-D (4 m); the closest point to D was B (4 m).
    assert (detour["TL"], detour["NE"], detour["OE"], detour["SR"]) == (5.0, 7.0, 4.0, 0.0)


@pytest.mark.parametrize(("entries", "message"), [
    (submission({"8_0": ["A"]}), "8_0: unknown instr_id"),
    (submission({"7_2": ["A"]}), "7_2: unknown instr_id"),
    (submission({"7_0": ["A", "C"]}), "7_0: step A -> C is not an edge"),
    (submission({"7_0": ["B", "C"]}), "7_0: starts at B"),
    ([{"instr_id": "7_1", "trajectory": []}], "7_1: empty or missing trajectory"),
    (submission({"7_0": ["A"]}) * 2, "7_0: appears more than once"),
])
def test_invalid_trajectories_name_the_instr_id(tiny: dict[str, Path], entries: list[dict[str, object]],
                                                message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_eval(tiny, entries) == 2
    assert message in capsys.readouterr().err


def test_real_data_matches_the_reference(shared_data: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    vectors = json.loads((shared_data / "conformance" / "r2r_metric_vectors.json").read_text())
    chosen: dict[str, dict[str, object]] = {}
    for record in vectors["records"][::7]:
        chosen.setdefault(f"{record['path_id']}_0", record)
    paths = {"conn": shared_data / "matterport" / "connectivity",
             "split": shared_data / "r2r" / "R2R_val_unseen.json", "root": tmp_path}
    out = tmp_path / "eval.json"
    assert run_eval(paths, submission({i: r["trajectory"] for i, r in chosen.items()}), out) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["count"] == len(chosen) > 50
    for episode in json.loads(out.read_text())["episodes"]:
        expected = chosen[episode["instr_id"]]["metrics"]
        assert all(episode[k] == pytest.approx(expected[k], abs=1e-6) for k in METRIC_KEYS)
    mean_spl = sum(r["metrics"]["SPL"] for r in chosen.values()) / len(chosen)
    assert printed["SPL"] == pytest.approx(mean_spl, abs=1e-9)


def test_split_names_a_split_and_episodes_names_a_file(tiny: dict[str, Path], tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """One meaning per flag: --split a split of --world, --episodes the file --trajectories scores against."""
    trajectories = tmp_path / "t.json"
    trajectories.write_text(json.dumps(submission({"7_0": ["A", "B"]})))
    assert main(["eval", "--connectivity", str(tiny["conn"]), "--split", str(tiny["split"]),
                 "--trajectories", str(trajectories)]) == 2
    assert "give the R2R episode file as --episodes" in capsys.readouterr().err
    assert main(["eval", "--agent", "shortest", "--world", str(tmp_path), "--episodes", str(tiny["split"]),
                 "--out", str(tmp_path / "o.json")]) == 2
    assert "--checkpoint and --agent take --split" in capsys.readouterr().err
    assert main(["eval", "--agent", "shortest", "--world", str(tmp_path), "--out", str(tmp_path / "o.json")]) == 2
    assert "need --split" in capsys.readouterr().err
