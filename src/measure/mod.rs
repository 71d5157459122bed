//! Measuring: approximations against exact answers ([`evaluate`]), pictures against the
//! converged one ([`converged`]), and terrain of any size made for measuring ([`synthetic`]).

pub mod converged;
pub mod evaluate;
pub mod synthetic;
