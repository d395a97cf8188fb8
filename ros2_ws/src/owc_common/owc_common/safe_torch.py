"""Load a torch.save file as data only, refusing a damaged or foreign file with the reason.

Used by every loader of a file a user names (policy checkpoints, Sim2Real models), so a bad
file is one clear error and never code that runs (``weights_only=True``) or a silently wrong
weight (torch does not check the zip's CRC-32s; ``zipfile.testzip`` does).
"""
from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any, Union


class TorchFileError(ValueError):
    """The file cannot be loaded; the message names the file and what is wrong."""


def load_data(path: Union[str, Path], what: str = "torch file") -> Any:
    """-> the object torch.save wrote to ``path`` (tensors, dicts, str, numbers only)."""
    import torch
    f = Path(path)
    if not f.is_file():
        raise TorchFileError(f"{f}: no such {what}")
    if not zipfile.is_zipfile(f):  # torch.save writes a zip; anything else is truncated/foreign
        raise TorchFileError(f"{f}: not a {what} (not a zip archive: truncated, or another "
                             "kind of file)")
    try:
        with zipfile.ZipFile(f) as z:
            names, bad_member = z.namelist(), z.testzip()
    except (zipfile.BadZipFile, OSError, EOFError) as e:
        raise TorchFileError(f"{f}: damaged {what} ({e})") from None
    if not any(n.endswith("/data.pkl") for n in names):  # a zip, but no torch.save archive
        raise TorchFileError(f"{f}: not a {what} (a zip archive without torch's data.pkl: "
                             "another kind of file, e.g. an .npz)")
    if bad_member is not None:
        raise TorchFileError(f"{f}: damaged {what} (CRC mismatch in {bad_member})")
    try:
        return torch.load(f, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        raise TorchFileError(f"{f}: the {what} holds objects other than tensors and plain "
                             "data; refused (loading it could run code)") from None
    except Exception as e:  # noqa: BLE001 - storage errors of a damaged file
        first = (str(e).strip().splitlines() or [""])[0]
        raise TorchFileError(f"{f}: damaged {what} ({type(e).__name__}: {first[:120]})") \
            from None
