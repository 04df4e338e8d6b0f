//! The integration suites, one module per concern (each was its own test binary before).

mod calib;
mod check_corpus;
mod config_files;
mod console_e2e;
mod coupling;
mod cues;
mod dataset;
mod dataset_edit;
mod disk_full;
mod force;
mod gesture;
mod headless;
mod kin_cli;
mod kinematics_reference;
mod layering;
mod mp4;
mod replay;
mod resim;
mod review;
mod rhythm;
mod ros;
mod safety;
mod swap;
mod teleop_core;
mod tracker;
mod ui;
