"""Collision checking: the checker contract, Drake's exact checker, the learned cache.

Public names (imported lazily, so that importing one light module, say the compiled
kernels, does not load Drake):

* :class:`Checker` and :class:`CheckerStats` (:mod:`highfive.collision.protocol`): the
  contract every checker implements;
* :class:`ClassicalChecker`, :func:`make_space`, :class:`Witness`
  (:mod:`highfive.collision.classical`): Drake's SceneGraph checker;
* :class:`CachedChecker`, :class:`CacheOptions` (:mod:`highfive.collision.cached`): the
  learned C-obstacle and free-space certificates in front of the exact checker;
* :class:`SceneModel`, :func:`build_scene_model`, :func:`add_scene_to_plant`
  (:mod:`highfive.collision.model`): the robot and the scene in one Drake plant.
"""

from __future__ import annotations

from highfive.util import lazy_exports

_EXPORTS = {
    "Checker": "protocol", "CheckerStats": "protocol",
    "ClassicalChecker": "classical", "Witness": "classical", "make_space": "classical",
    "CachedChecker": "cached", "CacheOptions": "cached",
    "SceneModel": "model", "build_scene_model": "model", "add_scene_to_plant": "model",
}

__all__ = sorted(_EXPORTS)


__getattr__ = lazy_exports(__name__, _EXPORTS)
