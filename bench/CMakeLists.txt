# benchmarks: print figures, never part of the test run
