//! Tests of `ptswarm-scenario`, one module per area.

/// Shared fixtures: a small valid scenario and assertion helpers.
mod common;
/// The loader never panics, whatever the input.
mod fuzz;
/// The generator's output loads and validates for every kind, size and several seeds.
mod generate;
/// Graph queries and the spanning-tree check against an independent closure.
mod graph;
/// `[[host]]`, `[placement]` and `host` keys: placement, ports, and their refusals.
mod hosts;
/// Every file of the scenario library loads.
mod library;
/// The `[network]` table: resolution, overrides, and its refusals with file and line.
mod network;
/// The paper scenario files load with exactly the model doc's numbers.
mod paper;
/// `Scenario::load` refusals: one test per validation rule, each checking file, line and field.
mod validation;
