"""The modules a synth worker process starts with (imported once, in the forkserver): light on purpose, so the
command line can start that server before it imports the simulator itself."""

SYNTH_WORKER_MODULES = ("drivemrp.render.sample_writer", "drivemrp.render.scene_prefetch")
