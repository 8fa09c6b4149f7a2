//! The lint rules, one per file; `ALL` is the registry (codes are stable).

mod constant_reads_data;
mod constant_redefined;
mod definition_hides_library;
mod division_by_zero;
mod extra_arguments;
mod function_argument;
mod long_name;
mod negated_power;
mod not_as_boolean;
mod too_few_arguments;
mod undefined_name;
mod unused_definition;
mod variable_cycle;

use super::Rule;

/// Every rule: what `lint` runs and `radcal lint --explain` looks codes up in.
pub const ALL: &[Rule] = &[
    undefined_name::RULE,
    too_few_arguments::RULE,
    extra_arguments::RULE,
    long_name::RULE,
    constant_reads_data::RULE,
    constant_redefined::RULE,
    definition_hides_library::RULE,
    variable_cycle::RULE,
    division_by_zero::RULE,
    negated_power::RULE,
    unused_definition::RULE,
    not_as_boolean::RULE,
    function_argument::RULE,
];
