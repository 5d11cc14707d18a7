use bevy::prelude::*;
fn main() {
    let _ = (glam::DVec2::ZERO, rayon::current_num_threads());
    let _ = rfd::FileDialog::new();
    let _: toml::Value = toml::from_str("a=1").unwrap();
    App::new().add_plugins(DefaultPlugins).add_plugins(bevy_egui::EguiPlugin::default()).run();
}
