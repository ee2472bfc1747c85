"""Benchmarks shipped with hexsitl: the simulator's throughput (`throughput`) and the peer probes it runs (`peers`)."""
