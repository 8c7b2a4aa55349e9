"""How close MiniLM puts the robustness set's room synonyms to the template room names (issue 11).

  crossmap bench synonym_similarity [--json]

The navigator reads MiniLM subwords. A room name it never saw in training ("carport") can only
act like a known one ("garage") if MiniLM already puts the two close together. This script
measures that ceiling for the HELD_OUT vocabulary (the robustness copies) and the AUGMENT
vocabulary (training augmentation), with three readings of a phrase:
  static      mean of its subwords' input embeddings (what the CMT's frozen word table holds);
  contextual  mean of its subwords' last-layer states inside "walk straight and stop in the X.";
  pooled      mean of the last-layer states of the phrase alone (all-MiniLM-L6-v2's sentence
              embedding, before normalisation).
For each synonym it reports the cosine to the nearest template name of its own room and of any
other room, and whether its own room is the nearest.
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections.abc import Callable

import torch

from crossmap_ros.model.language import minilm_path
from crossmap_ros.world.procedural.instructions import ROOM_WORDS
from crossmap_ros.world.spoken import AUGMENT, HELD_OUT, Vocabulary

CONTEXT = "walk straight and stop in the {}."


def _readers() -> dict[str, Callable[[str], torch.Tensor]]:
    from transformers import AutoModel, AutoTokenizer

    path = str(minilm_path())
    tokenizer = AutoTokenizer.from_pretrained(path, local_files_only=True)
    model = AutoModel.from_pretrained(path, local_files_only=True).eval()
    table = model.embeddings.word_embeddings.weight.detach()

    def subwords(phrase: str) -> list[int]:
        return tokenizer(phrase, add_special_tokens=False)["input_ids"]

    def states(text: str) -> tuple[list[int], torch.Tensor]:
        encoded = tokenizer(text, return_tensors="pt")
        with torch.no_grad():
            return encoded["input_ids"][0].tolist(), model(**encoded).last_hidden_state[0]

    def static(phrase: str) -> torch.Tensor:
        return table[subwords(phrase)].mean(0)

    def contextual(phrase: str) -> torch.Tensor:
        span = subwords(phrase)
        ids, hidden = states(CONTEXT.format(phrase))
        start = next(i for i in range(len(ids)) if ids[i:i + len(span)] == span)
        return hidden[start:start + len(span)].mean(0)

    def pooled(phrase: str) -> torch.Tensor:
        return states(phrase)[1].mean(0)

    return {"static": static, "contextual": contextual, "pooled": pooled}


def measure(vocabulary: Vocabulary, read: Callable[[str], torch.Tensor]) -> dict[str, float]:
    """Mean own-room and other-room cosine over the vocabulary's room synonyms, and how many
    have their own room nearest."""
    templates = {room: [read(name) for name in names] for room, names in ROOM_WORDS.items()}
    own, other, correct, total = [], [], 0, 0
    for room, synonyms in vocabulary.rooms.items():
        for synonym in synonyms:
            vector = read(synonym)
            best = {r: max(float(torch.cosine_similarity(vector, t, dim=0)) for t in ts)
                    for r, ts in templates.items()}
            own.append(best[room])
            other.append(max(score for r, score in best.items() if r != room))
            correct += max(best, key=best.__getitem__) == room
            total += 1
    return {"own_room_cos": statistics.fmean(own), "nearest_other_room_cos": statistics.fmean(other),
            "own_room_nearest": correct, "synonyms": total}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = [{"vocabulary": vocabulary.name, "reading": name, **measure(vocabulary, read)}
            for vocabulary in (HELD_OUT, AUGMENT) for name, read in _readers().items()]
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print("| vocabulary | reading | own-room cos | nearest other-room cos | own room nearest |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['vocabulary']} | {r['reading']} | {r['own_room_cos']:.3f} | "
              f"{r['nearest_other_room_cos']:.3f} | {r['own_room_nearest']}/{r['synonyms']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
