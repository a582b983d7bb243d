# multi-process tests on loopback
