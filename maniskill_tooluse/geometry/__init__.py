"""Bodies made of convex pieces, and the builders that make the tools and objects from their configs.

Importing the package registers the built-in builders (procedural shapes and mesh files) with
:mod:`.registry`; they import the registry for its decorator, so the registry never imports them."""
from . import builders, meshfile  # noqa: F401  (registration)
