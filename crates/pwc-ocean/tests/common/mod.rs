pub mod cf3;
pub mod nc3;
