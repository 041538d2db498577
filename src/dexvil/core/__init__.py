"""The values every layer shares: errors, registries, choice lists, the seed protocol, intervals, tasks, shift
factors, encoder registry and run configs. Light to import: no torch, no MuJoCo."""
