//! The report of a log: the paper's figures and tables, from the event log alone.
//!
//! [`analysis`] folds the events into runs and computes the paper's statistics (the
//! running max of the third quartile per phase, Table III, trials to 90 %, costs);
//! [`paired`] compares labelled arms with cold runs of the same seeds; [`transferred`]
//! shows what the carried sets scored on the new part; [`plot`] draws the figures (SVG
//! and PNG); [`tables`] writes the markdown. Pure: the
//! caller reads the log and writes the files.
#![deny(missing_docs)]

pub mod analysis;
pub mod paired;
pub mod plot;
pub mod tables;
pub mod transferred;
