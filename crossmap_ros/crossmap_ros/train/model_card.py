"""Measure an exported model pair and write its model card (MODEL.md) and metrics.json beside it.

Every number is measured on the exported files themselves (compact storage included), on full
splits of the world: the navigator's reference R2R metrics on val_seen and val_unseen, its SR on
the fixed stale-check subset (the floor of test_shipped_model.py), on the rewritten val_unseen
copies (world/robustness.py), and the speaker's text metrics, rooms on path, identical outputs
and followability (the navigator's metrics on the speaker's instructions for val paths).
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crossmap_ros.eval.speaker_quality import speaker_text_report
from crossmap_ros.eval.walkable import walkable_report
from crossmap_ros.model.checkpoint import weights_digest
from crossmap_ros.model.compact import minilm_word_digest
from crossmap_ros.model.describe import PathDescriber
from crossmap_ros.model.hardware import cpu_model_and_flags
from crossmap_ros.model.shipped import STALE_CHECK_RULE, STALE_CHECK_SPLIT, stale_check_rows
from crossmap_ros.eval.rollouts.scoring import NavigatorScorer
from crossmap_ros.world.procedural.rooms import NodeFacts
from crossmap_ros.world.r2r import Episode
from crossmap_ros.world.robustness import rewritten_episodes
from crossmap_ros.world.spoken import REWRITES
from crossmap_ros.world.world import World

VAL_SPLITS = ("val_seen", "val_unseen")
NAV_COLUMNS = ("SR", "SPL", "NE", "OSR", "nDTW", "SDTW", "CLS", "TL", "count")
TEXT_COLUMNS = ("BLEU-4", "ROUGE-L", "CIDEr", "SPICE_approx_100")
EXAMPLES = 3


def speaker_report(world: World, episodes: list[Episode], texts: list[str], facts: NodeFacts,
                   scorer: NavigatorScorer) -> dict[str, Any]:
    """A speaker's descriptions of `episodes` (one each) measured: text metrics, rooms on path and
    identical outputs, walkable and the goal (with the humans' first instructions as the
    ceiling), and followability by `scorer`'s navigator."""
    report = speaker_text_report(episodes, texts, facts.rooms)
    report["walkable"] = walkable_report(world, episodes, texts, facts.rooms, facts.seen)
    report["walkable_human"] = walkable_report(world, episodes, [ep.instructions[0] for ep in episodes],
                                               facts.rooms, facts.seen)
    labeled = [ep.with_instructions([text]) for ep, text in zip(episodes, texts)]
    report["followability"] = scorer.score(labeled)
    return report


def measure(model_dir: Path, world_dir: Path, device: str = "cpu", beam: int = 3,
            log: Any = print) -> dict[str, Any]:
    """All metrics of the pair in `model_dir` (cmt/, speaker/) on the world in `world_dir`."""
    start = time.monotonic()

    def note(line: str) -> None:
        log(f"{line} ({time.monotonic() - start:.0f} s)")

    world = World.load(world_dir)
    scorer = NavigatorScorer(world, model_dir / "cmt", device)
    lexicon = scorer.lexicon
    out: dict[str, Any] = {"navigator": {}, "robustness": {}, "speaker": {},
                           "precision": scorer.precision.to_dict(),
                           "reading": {"lexicon_words": len(lexicon.words), "lexicon_phrases": len(lexicon.phrases),
                                       "knowledge": lexicon.knowledge_note} if lexicon is not None else
                           {"knowledge": "as heard (no lexicon.json)"}}
    for split in VAL_SPLITS:
        out["navigator"][split] = scorer.score(world.split(split))
        note(f"navigator {split}: SR {out['navigator'][split]['SR']:.3f}")
    unseen = world.split(STALE_CHECK_SPLIT)
    rows = stale_check_rows(sum(len(ep.instructions) for ep in unseen))
    out["stale_check"] = {"split": STALE_CHECK_SPLIT, "rule": STALE_CHECK_RULE,
                          **scorer.score(unseen, np.asarray(rows))}
    for kind in REWRITES:
        out["robustness"][kind] = scorer.score(rewritten_episodes(unseen, kind))
        note(f"robustness {kind}: SR {out['robustness'][kind]['SR']:.3f}")
    describer = PathDescriber.from_checkpoints(model_dir / "cmt", model_dir / "speaker", device)
    out["decoding"] = {"beam": beam, "no_repeat_ngram": describer.no_repeat_ngram,
                       "length_penalty": describer.length_penalty}
    facts = NodeFacts.load(world_dir, world.graphs)
    for split in VAL_SPLITS:
        episodes = world.split(split)
        texts = describer.describe_episodes(world, episodes, beam)
        report = speaker_report(world, episodes, texts, facts, scorer)
        report["examples"] = [{"path_id": ep.path_id, "human": ep.instructions[0], "speaker": text}
                              for ep, text in zip(episodes[:EXAMPLES], texts)]
        out["speaker"][split] = report
        note(f"speaker {split}: SPICE~ {report['text']['SPICE_approx_100']:.1f}, "
             f"followability SR {report['followability']['SR']:.3f}")
    out["measure_seconds"] = round(time.monotonic() - start, 1)
    return out


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).resolve().parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def _read_json(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text()) if path.is_file() else {}


def _run_results(run: Path) -> dict[str, Any]:
    """results.json of a run; for a run stopped before it (no results), its last train.csv row."""
    results = _read_json(run / "results.json")
    if results or not (run / "train.csv").is_file():
        return results
    rows = list(csv.DictReader((run / "train.csv").open()))
    return {"updates": rows[-1]["update"], "train_seconds": rows[-1]["train_seconds"],
            "note": "stopped before its results.json"} if rows else {}


def provenance(cmt_src: Path, speaker_src: Path, world_dir: Path, model_dir: Path,
               commands: list[str], commit: str | None) -> dict[str, Any]:
    """Where the model came from: commands, commit, world, training runs and time, machine, files."""
    cmt_run, speaker_run = Path(cmt_src).resolve().parent, Path(speaker_src).resolve().parent
    world_meta = _read_json(Path(world_dir) / "world.json")
    val = Path(world_dir) / "r2r" / f"R2R_{STALE_CHECK_SPLIT}.json"
    files = {str(p.relative_to(model_dir)): p.stat().st_size for p in sorted(model_dir.rglob("*")) if p.is_file()}
    head = _git("rev-parse", "HEAD")
    return {
        "commands": commands,
        "commit": commit or head, "export_commit": head,
        # tracked files only: an untracked scratch file or link is not a change to the code
        "export_tree_dirty": bool(_git("status", "--porcelain", "--untracked-files=no")),
        "exported_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "world": {"dir": str(world_dir), "name": world_meta.get("name"), "seed": world_meta.get("seed"),
                  "houses": world_meta.get("houses"),
                  f"{STALE_CHECK_SPLIT}_sha256": hashlib.sha256(val.read_bytes()).hexdigest()},
        "cmt_run": {"dir": str(cmt_run), "results": _run_results(cmt_run),
                    "run": _read_json(cmt_run / "run.json")},
        "speaker_run": {"dir": str(speaker_run), "results": _run_results(speaker_run)},
        "machine": {"cpu": cpu_model_and_flags()[0], "cores": os.cpu_count(), "python": platform.python_version(),
                    "torch": torch.__version__, "torch_threads": torch.get_num_threads()},
        "storage": {"files": files, "total_bytes": sum(files.values()), "minilm_word_sha256": minilm_word_digest(),
                    "weights_sha256": {part: weights_digest(model_dir / part) for part in ("cmt", "speaker")}},
    }


TRAINING_PROVENANCE = ("commands", "commit", "cmt_run", "speaker_run")
"""What a re-export of already exported weights keeps from the earlier card: how they were trained."""
PARTS = ("cmt", "speaker")
SPEAKER_COMMAND = "--phase speaker"
"""How a card's command list tells the speaker's training command from the navigator's."""


def carry_training_provenance(prov: dict[str, Any], earlier_card: Path) -> dict[str, Any]:
    """`prov` of a re-export with the training part of `earlier_card` (its metrics.json) for each
    part whose weights it still ships byte for byte, so re-measuring a shipped model keeps the
    commands, commit and runs that made it, and a new speaker beside the shipped navigator keeps
    the navigator's while its own come from this export (`--command`, this commit, its run)."""
    earlier = _read_json(earlier_card).get("provenance")
    if not earlier or any(key not in earlier for key in TRAINING_PROVENANCE):
        raise ValueError(f"{earlier_card}: not a model card's metrics.json (needs provenance with "
                         f"{', '.join(TRAINING_PROVENANCE)})")
    before = earlier.get("storage", {}).get("weights_sha256", {})
    now = prov["storage"]["weights_sha256"]
    kept = [part for part in PARTS if before.get(part) == now[part]]
    if not kept:
        raise ValueError(f"{earlier_card}: this export ships none of that card's weights (sha256 differ), "
                         "so there is no training provenance to carry over")
    carried = {"reexport_of": {"card": str(earlier_card), "exported_utc": earlier.get("exported_utc"),
                               "export_commit": earlier.get("export_commit"), "parts": kept}}
    if len(kept) == len(PARTS):
        return {**prov, **{key: earlier[key] for key in TRAINING_PROVENANCE}, **carried}
    old_speaker = [c for c in earlier["commands"] if SPEAKER_COMMAND in c]
    old_cmt = [c for c in earlier["commands"] if SPEAKER_COMMAND not in c]
    if kept == ["cmt"]:
        return {**prov, "commands": [*old_cmt, *prov["commands"]], "commit": earlier["commit"],
                "speaker_commit": prov["commit"], "cmt_run": earlier["cmt_run"], **carried}
    return {**prov, "commands": [*prov["commands"], *old_speaker], "speaker_commit": earlier["commit"],
            "speaker_run": earlier["speaker_run"], **carried}


def _table(rows: dict[str, dict[str, Any]], columns: tuple[str, ...]) -> list[str]:
    lines = ["| | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for name, m in rows.items():
        cells = [f"{m[c]:.3f}" if isinstance(m.get(c), float) else str(m.get(c, "")) for c in columns]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def _precision(record: dict[str, Any]) -> str:
    """'fp32 (auto: ...)' from a record's resolved precision; runs from before it say what they asked."""
    resolved = record.get("precision")
    if isinstance(resolved, dict):
        return f"{resolved['used']} ({resolved['reason']})"
    asked = record.get("train_config", {}).get("precision")
    return f"{asked} (as configured; resolved precision not recorded)" if asked else "not recorded"


def _reading(reading: dict[str, Any]) -> str:
    if "lexicon_words" not in reading:
        return reading.get("knowledge", "not recorded")
    return (f"{reading['lexicon_words']}-word lexicon with {reading['lexicon_phrases']} training bigrams "
            f"(model/lexicon.py), {reading['knowledge']}")


def _seconds(results: dict[str, Any]) -> str:
    seconds = results.get("train_seconds")
    return "unknown" if seconds is None else f"{float(seconds) / 60:.1f} min ({float(seconds):.0f} s)"


def render_card(prov: dict[str, Any], metrics: dict[str, Any]) -> str:
    """MODEL.md: provenance, then every measured table."""
    cmt_results, speaker_results = prov["cmt_run"]["results"], prov["speaker_run"]["results"]
    train_config = prov["cmt_run"]["run"].get("train_config", {})
    world = prov["world"]
    lines = ["# The shipped model: CMT navigator + CrossMap Speaker", "",
             "Loaded by default (no checkpoint given) by the navigator and speaker nodes, `crossmap demo` and",
             "`crossmap describe` (model/shipped.py). Weights: compact safetensors (model/compact.py); the frozen",
             "MiniLM word table is rebuilt from the installed MiniLM package and checked by its sha256.", "",
             "## How it was made", "", "```bash", *prov["commands"], "```", "",
             f"- commit: `{prov['commit']}`"
             + (f" (navigator), `{prov['speaker_commit']}` (speaker)" if prov.get("speaker_commit") else "")
             + f" (exported at `{prov['export_commit']}`"
             f"{', working tree had uncommitted changes' if prov['export_tree_dirty'] else ''}), {prov['exported_utc']} UTC",
             f"- world: {world['name']}, seed {world['seed']}, {world['houses']} houses "
             f"(`crossmap world make`); {STALE_CHECK_SPLIT} file sha256 `{world[f'{STALE_CHECK_SPLIT}_sha256'][:16]}...`",
             f"- navigator training: {_seconds(cmt_results)}, {cmt_results.get('updates', '?')} updates, best at "
             f"update {cmt_results.get('best_update', '?')}; preset fields: model_size "
             f"{train_config.get('model_size', '?')}, batch {train_config.get('batch_size', '?')}, pre-training updates "
             f"{train_config.get('pretrain_updates', '?')}, teacher mix {train_config.get('finetune_teacher_mix', '?')}",
             f"- speaker training: {_seconds(speaker_results)}, {speaker_results.get('updates', '?')} updates, best at "
             f"update {speaker_results.get('best_update', '?')}",
             f"- machine (training time above; every metric below measured at export): {prov['machine']['cpu']}, "
             f"{prov['machine']['cores']} cores, torch {prov['machine']['torch']}, "
             f"{prov['machine']['torch_threads']} thread(s)",
             f"- precision: training {_precision(prov['cmt_run']['run'])}; the metrics below "
             f"{_precision(metrics)}",
             f"- storage: {prov['storage']['total_bytes'] / 1e6:.2f} MB in {len(prov['storage']['files'])} files "
             f"({', '.join(prov['storage']['files'])})",
             *([f"- weights sha256: cmt `{digests['cmt'][:16]}...`, speaker `{digests['speaker'][:16]}...`"]
               if (digests := prov["storage"].get("weights_sha256")) else []),
             f"- reading instructions: {_reading(metrics.get('reading', {}))}",
             *([f"- re-exported from the weights of the card exported {again['exported_utc']} UTC at "
                f"`{again['export_commit']}`: training provenance carried over for the "
                f"{' and '.join({'cmt': 'navigator', 'speaker': 'speaker'}[p] for p in again.get('parts', PARTS))}, "
                "every metric re-measured"]
               if (again := prov.get("reexport_of")) else []), "",
             "## Navigator (full splits, greedy, reference R2R metrics, the exported weights)", ""]
    lines += _table(metrics["navigator"], NAV_COLUMNS)
    source = cmt_results.get("splits", {})
    if source:
        lines += ["", "The same splits as the training run scored its fp32 best checkpoint (results.json):", ""]
        lines += _table(source, NAV_COLUMNS)
    stale = metrics["stale_check"]
    lines += ["", f"Stale check: SR {stale['SR']:.3f} on the fixed {stale['count']}-instruction subset "
              f"({stale['rule']}); test_shipped_model.py requires it to stay within its tolerance.", "",
              "## Language as people speak it (val_unseen rewritten, held-out vocabulary)", "",
              "`crossmap world robustness` writes these copies; the vocabulary is world/spoken.py's HELD_OUT, which",
              "training augmentation never uses.", ""]
    base = metrics["navigator"]["val_unseen"]["SR"]
    rows = {"original": metrics["navigator"]["val_unseen"],
            **{k: {**m, "SR drop": base - m["SR"]} for k, m in metrics["robustness"].items()}}
    lines += _table(rows, ("SR", "SPL", "NE", "SR drop", "count"))
    decoding = metrics["decoding"]
    lines += ["", "## Speaker", "",
              f"Decoding: beam {decoding['beam']}, no repeated {decoding['no_repeat_ngram']}-gram, length penalty "
              f"{decoding['length_penalty']}. Every path of each split, one instruction each, from the episode's start "
              "heading. Text metrics against the split's human instructions (eval/text_metrics.py; SPICE is the "
              "approximation of eval/spice_approx.py). Rooms on path and identical outputs: eval/speaker_quality.py "
              "(the human figure is the same measure on the humans' instructions).", ""]
    speaker = metrics["speaker"]
    lines += _table({s: r["text"] for s, r in speaker.items()}, TEXT_COLUMNS)
    lines += ["", "| | rooms on path (speaker) | rooms on path (human) | identical outputs (speaker) | "
              "identical (human) | followability SR | followability SPL |", "|---|---|---|---|---|---|---|"]
    for split, r in speaker.items():
        rooms, rooms_h = r.get("rooms", {}), r.get("rooms_human", {})
        lines.append(f"| {split} | {rooms.get('rooms_on_path', float('nan')):.3f} | "
                     f"{rooms_h.get('rooms_on_path', float('nan')):.3f} | {r['identical']['identical_fraction']:.3f} | "
                     f"{r['identical_human']['identical_fraction']:.3f} | {r['followability']['SR']:.3f} | "
                     f"{r['followability']['SPL']:.3f} |")
    if all("walkable" in r for r in speaker.values()):
        lines += ["", "Walkable (eval/walkable.py): the first direction named agrees with the first edge; no "
                  "direction named; the text ends as a sentence ends.", "",
                  "| | first move agrees (speaker) | (human) | no direction named (speaker) | complete (speaker) "
                  "| (human) |", "|---|---|---|---|---|---|"]
        for split, r in speaker.items():
            mine, human = r["walkable"], r["walkable_human"]
            lines.append(f"| {split} | {mine['first_move_agrees']:.3f} | {human['first_move_agrees']:.3f} | "
                         f"{mine['first_move_unnamed']:.3f} | {mine['complete']:.3f} | {human['complete']:.3f} |")
    if all("goal_room_named" in r.get("walkable", {}) for r in speaker.values()):
        lines += ["", "The goal (eval/walkable.py): the room where the text stops is the goal node's; the text "
                  "names an object where it stops; that object is one the goal node sees.", "",
                  "| | goal room named (speaker) | (human) | names an object (speaker) | (human) "
                  "| object seen from the goal (speaker) | (human) |", "|---|---|---|---|---|---|---|"]
        for split, r in speaker.items():
            mine, human = r["walkable"], r["walkable_human"]
            lines.append(" | ".join([f"| {split}", *(f"{m[key]:.3f}" for key in
                                                     ("goal_room_named", "goal_object_named", "goal_object_visible")
                                                     for m in (mine, human))]) + " |")
    lines += ["", "Examples (val_unseen):", ""]
    for example in speaker["val_unseen"]["examples"]:
        lines += [f"- path {example['path_id']}: human \"{example['human']}\"; speaker \"{example['speaker']}\""]
    lines += ["", "## Reproduce", "", "Run the commands above on the same commit, then the export:", "", "```bash",
              prov.get("export_command", "crossmap export-model ..."), "```", ""]
    return "\n".join(lines)
