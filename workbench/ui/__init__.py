"""The browser workbench (viser): the only package that imports viser.

Layers, each importing only those above it: ``session``, ``worker``, ``cellscene``, ``draw``,
``timeline``, ``camera``, ``regions`` (the region choice), ``state``, ``library``, ``panels``,
``waves`` (no viser), then ``controls``, ``roles`` (shared or presenter mode), ``scene``,
``animator``, ``presenter``, ``picker`` (clicks on the part), ``display`` (viser handles),
``record`` (the offline demo), then ``app``, which wires them and which nothing imports but the CLI (``serve``, ``record``) and the bench. ``ui`` may import the core
(params, part, plan, export), robot and sim; none of them may import ``ui``.
"""
