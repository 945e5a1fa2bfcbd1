"""The renderers by name, for ``vision.renderer`` and ``--renderer`` (replicate.rendering
draws with them): OpenGL through EGL (``gl``), pybullet's TinyRenderer (``tiny``), or
OpenGL when an EGL context can be created and TinyRenderer otherwise (``auto``; setting
the environment variable REPLICATE_NO_GL to a non-empty value makes it choose
TinyRenderer). Kept apart from replicate.rendering so that reading an experiment file
imports no renderer."""

RENDERERS = ("auto", "gl", "tiny")
