"""The stereo benchmarks, one module per benchmark or family of them, on a shared base.

- :mod:`.base`: :class:`~.base.StereoDataset` (scanning, file lists, problem reports, loading), the
  :class:`~.base.PairFiles` of a sample, and the image and disparity readers;
- :mod:`.sceneflow`: SceneFlow (FlyingThings3D, Driving, Monkaa);
- :mod:`.kitti`: KITTI 2012 and 2015;
- :mod:`.scene_folders`: Middlebury 2014 (and 2021) and ETH3D, one folder per scene;
- :mod:`.drivingstereo`: DrivingStereo;
- :mod:`.stereo_folder`: your own folder of pairs, with disparity or depth ground truth.

:mod:`lightstereo.data.datasets` re-exports them with the factory (``build_dataset``) and describes the
sample dict they all return.
"""
