"""The synthetic dataset's scenes: the exact two-view renderer, textures, and the scene families.

- :mod:`.rendering`: analytic shapes, layers (shape, disparity field, texture) and :func:`render`, which
  draws both views, the disparity maps and the occlusion mask of a list of layers;
- :mod:`.textures`: scikit-image's photographs, a folder of extra photographs, procedural patterns;
- :mod:`.objects`: the ``default`` family, layered objects over a backdrop;
- :mod:`.perspective`: planar polygons seen by a pinhole pair, turned into layers (driving, room);
- :mod:`.driving` and :mod:`.room`: the ``driving`` and ``room`` families;
- :mod:`.photometric`: camera effects applied to rendered views (exposure, glare, grey, JPEG).

:class:`lightstereo.data.synthetic.SyntheticStereo` is the dataset built on them.
"""
