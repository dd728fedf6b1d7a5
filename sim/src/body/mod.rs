//! Body specification, state and discrete actions.
