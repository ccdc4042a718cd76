"""MotionBenchMaker on the Panda (``pbds bench mbm``): loader, mesh collision judge, runner."""
