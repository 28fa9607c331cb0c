"""The ``-H`` model files of a tool's run, read together and saved back one by one."""
from __future__ import annotations

import os

from gaitkit.errors import UsageError
from gaitkit.htk.mmf import load_mmfs, write_mmf

__all__ = ["MacroFiles"]


class MacroFiles:
    """The ``-H`` files of a run, read together and re-saved one by one.

    HTK saves every loaded MMF back under its own name in the ``-M``
    directory, each holding the macros and models that came from it
    (fixtures README quirk 13).

    Parameters
    ----------
    paths : sequence of str
        The ``-H`` files, in order.
    hmm_list : str or sequence, optional
    extra : sequence of str
        Model files loaded after the ``-H`` files (HInit/HRest's positional
        prototype).
    """

    def __init__(self, paths, hmm_list=None, extra=()):
        self.paths = list(paths) + list(extra)
        if not self.paths:
            raise UsageError("no model files given")
        loaded = load_mmfs(self.paths, hmm_list)
        self.model_set = loaded.model_set
        self.order = loaded.order
        self.origin = loaded.origin
        self.owned = [([], []) for _ in self.paths]
        for (kind, name), index in loaded.origin.items():
            if kind == "h":
                self.owned[index][0].append(name)
            elif kind != "o":
                self.owned[index][1].append((kind, name))

    def source_of(self, model_name, gaussian) -> str:
        """Where a model's Gaussian was read: ``"in file F"`` or, for a
        macro, ``"(macro ~i "name" in file F)"``."""
        macros = self.model_set.macros
        for kind in ("i", "m", "s"):
            for name, obj in macros.get(kind, {}).items():
                if kind == "i":
                    hit = obj is gaussian.inv_covar
                elif kind == "m":
                    hit = obj is gaussian
                else:
                    hit = any(mix.gaussian is gaussian for stream in obj.streams
                              for mix in stream.mixtures)
                index = self.origin.get((kind, name))
                if hit and index is not None:
                    return f"(macro ~{kind} \"{name}\" in file {self.paths[index]})"
        index = self.origin.get(("h", model_name))
        return f"in file {self.paths[index]}" if index is not None else ""

    def rename_model(self, old, new):
        """Give model `old` the name `new` (HInit ``-o``)."""
        ms = self.model_set
        hmm = ms.hmms.pop(old)
        hmm.name = new
        ms.hmms[new] = hmm
        for hmms, _ in self.owned:
            for k, n in enumerate(hmms):
                if n == old:
                    hmms[k] = new
        if ("h", old) in self.order:
            self.order[("h", new)] = self.order.pop(("h", old))

    def save(self, out_dir, *, binary=False, rename=None, only=None):
        """Write each file into `out_dir` (``None``: over the inputs).

        Parameters
        ----------
        rename : dict, optional
            Input path -> output base name.
        only : sequence of int, optional
            Indices of the files to write (default all that hold something).

        Returns
        -------
        list of str
            The files written.
        """
        written = []
        for index, (path, (hmms, macros)) in enumerate(zip(self.paths, self.owned)):
            if only is not None and index not in only:
                continue
            if not hmms and not macros:
                continue
            base = (rename or {}).get(path, os.path.basename(path))
            target = os.path.join(out_dir, base) if out_dir else path
            write_mmf(target, self.model_set, binary=binary, names=list(hmms),
                      macros=list(macros), order=self.order)
            written.append(target)
        return written
