"""What perturbs the robot: platform tilt and translation waveforms, pushes on the torso, and the
:class:`~posturob_mj.stimuli.disturbance.Disturbance` that bundles them for an engine."""
