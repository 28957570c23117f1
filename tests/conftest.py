"""Test configuration: strict numpy rank promotion for every test."""

import jax

jax.config.update("jax_numpy_rank_promotion", "raise")
