"""Fuzz the demonstration reader (`hrca.recording.read_demonstration`, HDF5) two ways.

First byte even: the rest is the file's bytes (libFuzzer mutates valid files). First byte odd:
the rest drives edits of a valid file made by `DemonstrationWriter` (attributes deleted or
set to values of any type and shape, datasets replaced by others of any shape and dtype,
deleted or shortened, groups deleted). Documented error: FileFormatError.
"""

import contextlib
import shutil
import sys

import atheris
import h5py
import numpy as np
from _harness import fuzz, scratch_file

with atheris.instrument_imports(include=["hrca"]):
    from hrca.errors import FileFormatError
    from hrca.recording import read_demonstration

PATH = scratch_file(".h5")
BASES: list = []
DTYPES = ("f8", "f4", "i4", "u1", "?", "S8", "str")


def _value(fdp: atheris.FuzzedDataProvider):
    """A fuzzed attribute or dataset value: a scalar, a string or an array of any dtype."""
    kind = fdp.ConsumeIntInRange(0, 6)
    if kind == 0:
        return fdp.ConsumeInt(8)
    if kind == 1:
        return fdp.ConsumeRegularFloat() if fdp.ConsumeBool() else fdp.ConsumeFloat()
    if kind == 2:
        return fdp.ConsumeUnicodeNoSurrogates(fdp.ConsumeIntInRange(0, 40))
    if kind == 3:
        return fdp.ConsumeBytes(fdp.ConsumeIntInRange(0, 40))
    if kind == 4:
        return fdp.ConsumeBool()
    shape = tuple(fdp.ConsumeIntInRange(0, 7) for _ in range(fdp.ConsumeIntInRange(0, 3)))
    dtype = DTYPES[fdp.ConsumeIntInRange(0, len(DTYPES) - 1)]
    count = int(np.prod(shape))
    if dtype == "str":
        return (
            np.array([str(fdp.ConsumeInt(2)) for _ in range(count)], dtype=object)
            .reshape(shape)
            .astype(h5py.string_dtype())
        )
    raw = fdp.ConsumeBytes(count * np.dtype(dtype).itemsize)
    raw += bytes(count * np.dtype(dtype).itemsize - len(raw))
    return np.frombuffer(raw, dtype=dtype).reshape(shape)


def _edit(f: h5py.File, fdp: atheris.FuzzedDataProvider) -> None:
    names: list[str] = ["/"]
    f.visit(lambda name: names.append("/" + name))
    name = names[fdp.ConsumeIntInRange(0, len(names) - 1)]
    node = f[name]
    action = fdp.ConsumeIntInRange(0, 5)
    attributes = sorted(node.attrs)
    if action == 0 and attributes:
        del node.attrs[attributes[fdp.ConsumeIntInRange(0, len(attributes) - 1)]]
    elif action in (0, 1):
        choices = [*attributes, "extra"]
        node.attrs[choices[fdp.ConsumeIntInRange(0, len(choices) - 1)]] = _value(fdp)
    elif name != "/" and action == 2:
        del f[name]
    elif name != "/" and action == 3:
        del f[name]
        f[name] = _value(fdp)
    elif isinstance(node, h5py.Dataset) and node.maxshape and node.maxshape[0] is None:
        node.resize(fdp.ConsumeIntInRange(0, node.shape[0] + 2), axis=0)
    elif isinstance(node, h5py.Group):
        node[f"extra{fdp.ConsumeIntInRange(0, 2)}"] = _value(fdp)


def one_input(data: bytes) -> None:
    if not data:
        return
    if data[0] & 1:
        fdp = atheris.FuzzedDataProvider(data[1:])
        shutil.copyfile(BASES[fdp.ConsumeIntInRange(0, len(BASES) - 1)], PATH)
        try:
            with h5py.File(PATH, "r+") as f:
                for _ in range(fdp.ConsumeIntInRange(1, 4)):
                    _edit(f, fdp)
        except (ValueError, TypeError, OSError):
            return  # h5py refused the edit (a string with NUL, ...): no input for hrca
    else:
        PATH.write_bytes(data[1:])
    with contextlib.suppress(FileFormatError):
        read_demonstration(PATH)


if __name__ == "__main__":
    from seeds import demonstration_files

    BASES.extend(demonstration_files(PATH.parent))  # closed files: h5py edits them in place
    fuzz("demonstration", one_input)
    sys.exit(0)
