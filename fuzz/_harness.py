"""What every fuzz target shares: its seed corpus, a scratch file, the documented errors.

A target is ``python fuzz/<target>.py [libFuzzer options] [corpus folders]``; without a corpus
folder it fuzzes ``fuzz/corpus/<target>/``, written first from hrca's own writers
(`seeds.write_seeds`) when empty. An exception that escapes the target's `one_input` is a crash
(a RuntimeWarning too, as in the test suite): libFuzzer saves the input (``crash-<sha1>``) and
stops.
"""

from __future__ import annotations

import logging
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import atheris

FUZZ_DIR = Path(__file__).resolve().parent
CORPUS_DIR = FUZZ_DIR / "corpus"


def scratch_file(suffix: str) -> Path:
    """A file in a fresh temporary folder (one per process) that each input is written to."""
    return Path(tempfile.mkdtemp(prefix="hrca-fuzz-")) / f"input{suffix}"


def fuzz(target: str, one_input: Callable[[bytes], None]) -> None:
    """Run libFuzzer on `one_input` with the command line's options (and `target`'s corpus)."""
    from seeds import write_seeds

    warnings.simplefilter("error", RuntimeWarning)  # as the test suite: an overflow is a bug
    logging.disable(logging.WARNING)  # the readers log what they leave out of each input
    args = list(sys.argv)
    if not any(not arg.startswith("-") for arg in args[1:]):
        corpus = CORPUS_DIR / target
        if not corpus.is_dir() or not any(corpus.iterdir()):
            write_seeds(target)
        args.append(str(corpus))
    atheris.Setup(args, one_input)
    atheris.Fuzz()
