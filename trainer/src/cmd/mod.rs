//! The trainer's commands, one module each.

pub mod bench;
pub mod bench_net;
pub mod compare;
pub mod demos;
pub mod heatmap;
pub mod render;
pub mod replay;
pub mod rm;
pub mod serve;
pub mod train;

use dqrm_shared::task::OracleOrder;

/// `--order fixed|arbitrary`.
pub fn parse_order(s: &str) -> Result<OracleOrder, String> {
    match s {
        "fixed" => Ok(OracleOrder::Fixed),
        "arbitrary" => Ok(OracleOrder::Arbitrary),
        _ => Err(format!("unknown order {s:?}; use fixed or arbitrary")),
    }
}
