"""StyleG1 benchmarks: `make bench` prints one `name: value unit` line per figure."""
