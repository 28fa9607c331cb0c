"""HTK's own file formats, read and written so that HTK accepts them.

Submodules (import the one you need; nothing heavy is imported here):

``param``
    Parameter files: the 12-byte header, parameter kinds and qualifiers,
    float32 data, ``_C`` compression, ``_K`` checksums, both byte orders.
``deltas``
    HCopy's regression deltas, accelerations and third differentials in
    float32, ``_Z`` mean removal, HTS ``.win`` windows, kind conversion.
``config``
    HTK configuration files (``KEY = value``, ``TOOL: KEY = value``).
``script``
    ``-S`` script files, including ``logical=physical[start,end]``.
``hlist``
    The text HList prints for a parameter file.
``hcopy``
    HCopy's read / convert / cut / concatenate / save of parameter files.
``label``
    Label files and master label files (MLFs).
``lattice``
    Word networks in HTK's Standard Lattice Format (SLF).
``dictionary``
    Pronunciation dictionaries (HDict).
``hmmlist``
    HMM lists (``logical [physical]``), the one reader of them.
``grammar``
    HParse grammars and their compilation to a word network.
``mmf``
    MMF model files, text and binary.
"""
