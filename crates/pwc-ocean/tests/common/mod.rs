pub mod nc3;
