"""Princeton WordNet 3.0, read with NLTK's reader from the database a system package installs.

The navigator's general knowledge of words (model/knowledge.py) comes from WordNet. NLTK's own
copy is a download (not possible on an offline robot), so the database is read from the folder a
package manager installs: Debian's and Ubuntu's `wordnet-base` puts it in /usr/share/wordnet
(`apt install wordnet-base`); CROSSMAP_WORDNET names another folder with the same files
(data.noun, index.noun, ...). That folder lacks one small file NLTK's reader wants, `lexnames`
(the 45 lexicographer file names, fixed by the WordNet 3.0 format), so the reader is given it
from here, and it skips the mapping to NLTK's download that only multilingual lookups need.
"""

from __future__ import annotations

import io
import os
import warnings
from functools import lru_cache
from pathlib import Path

WORDNET_ENV = "CROSSMAP_WORDNET"
SYSTEM_FOLDERS = (Path("/usr/share/wordnet"),)
"""Where Debian's and Ubuntu's wordnet-base install the database."""
REQUIRED_FILES = ("index.noun", "data.noun", "index.verb", "data.verb", "index.adj", "data.adj",
                  "index.adv", "data.adv")
_LEXNAMES = ("adj.all adj.pert adv.all noun.Tops noun.act noun.animal noun.artifact noun.attribute noun.body "
             "noun.cognition noun.communication noun.event noun.feeling noun.food noun.group noun.location "
             "noun.motive noun.object noun.person noun.phenomenon noun.plant noun.possession noun.process "
             "noun.quantity noun.relation noun.shape noun.state noun.substance noun.time verb.body verb.change "
             "verb.cognition verb.communication verb.competition verb.consumption verb.contact verb.creation "
             "verb.emotion verb.motion verb.perception verb.possession verb.social verb.stative verb.weather "
             "adj.ppl").split()
_SYNTACTIC_CATEGORY = {"adj": 3, "adv": 4, "noun": 1, "verb": 2}
LEXNAMES_TEXT = "".join(f"{i:02d}\t{name}\t{_SYNTACTIC_CATEGORY[name.split('.')[0]]}\n"
                        for i, name in enumerate(_LEXNAMES))
"""WordNet 3.0's lexnames file: number, lexicographer file, syntactic category."""


def wordnet_folder() -> tuple[Path | None, str]:
    """The folder holding the WordNet database, or None and why there is none."""
    named = os.environ.get(WORDNET_ENV)
    candidates = [Path(named)] if named else list(SYSTEM_FOLDERS)
    for folder in candidates:
        missing = [name for name in REQUIRED_FILES if not (folder / name).is_file()]
        if not missing:
            return folder, ""
        if named:
            return None, f"{WORDNET_ENV}={named} lacks WordNet files: {', '.join(missing)}"
    return None, ("no WordNet database (install the package wordnet-base: apt install wordnet-base, "
                  f"or set {WORDNET_ENV} to a folder with index.noun, data.noun, ...)")


@lru_cache(maxsize=4)
def _open(folder: Path):  # -> WordNetCorpusReader
    import nltk
    from nltk.corpus.reader.wordnet import WordNetCorpusReader

    class SystemWordNet(WordNetCorpusReader):
        """NLTK's reader over a system folder: lexnames supplied, no mapping to NLTK's download."""

        def open(self, file: str):
            if file == "lexnames":
                return io.StringIO(LEXNAMES_TEXT)
            return super().open(file)

        def map_wn(self, version: str = "wordnet") -> None:
            return None

    if str(folder) not in nltk.data.path:
        nltk.data.path.append(str(folder))  # NLTK only opens files under a folder it was told of
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "multilingual functions are not available": not used
        return SystemWordNet(str(folder), None)


def open_wordnet():  # -> tuple[WordNetCorpusReader | None, str]
    """NLTK's WordNet reader over the system database, or None and the reason (no NLTK, no data)."""
    folder, why = wordnet_folder()
    if folder is None:
        return None, why
    try:
        return _open(folder), ""
    except ImportError:
        return None, "the Python package nltk is not installed (pip install nltk)"
    except (OSError, ValueError, AssertionError) as error:
        return None, f"WordNet at {folder} could not be read: {error}"
