"""The jobs a command runs on environments, experts and students: evaluation, collection, re-rendering a
dataset, videos."""
