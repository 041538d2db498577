"""The simulator: the visual Adroit env, its renderer, shift application, shaped rewards, gymnasium ids,
episode rollouts and recording."""
