"""The runtime of hapgen: the scene runner (validate, build, run, plot) around the C/C++ servo loop."""
