"""The 3-D view in the browser (``cobot3d view``; viser, the optional extra ``view``).

Only :mod:`cobot3d.view.app` and :mod:`cobot3d.view.scene` import viser, inside their
functions' reach; :mod:`cobot3d.view.sources` (where states come from) and
:mod:`cobot3d.view.human` (the drag as the person at the handle) do not, and the body
poses are :mod:`cobot3d.kinematics.poses`. docs/viewer.md describes the viewer.
"""

__all__: list[str] = []
