"""The five spaces of chapter 4: configuration → joint → sphere → coupling → steering.

One module per space map (:mod:`joint`, :mod:`sphere`, :mod:`coupling`) and the chain
through all of them (:mod:`chain`). Most users call these through :class:`cobot3d.Robot`.
"""
