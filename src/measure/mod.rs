//! Measuring: approximations against exact answers ([`evaluate`]), and terrain of any size
//! made for measuring ([`synthetic`]).

pub mod evaluate;
pub mod synthetic;
