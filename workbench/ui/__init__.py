"""The browser workbench (viser): the only package that imports viser.

Layers, each importing only those above it: ``session``, ``worker``, ``cellscene``, ``draw``,
``timeline``, ``state``, ``library``, ``panels``, ``waves`` (no viser), then ``controls``, ``scene``,
``animator``, ``presenter``, ``display`` (viser handles), then ``app``, which wires them and which
nothing imports but the CLI (``serve``) and the bench. ``ui`` may import the core (params, part,
plan, export), robot and sim; none of them may import ``ui``.
"""
