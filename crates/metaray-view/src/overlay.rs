//! Presentation: the window, the traced picture as egui's texture, the overlay of figures, the
//! Scene panel (its numbers from the settings table) and the window's capture.

use super::*;

impl App {
    pub(crate) fn draw(&mut self) {
        let accumulating = self.accumulates();
        let Some(g) = &mut self.graphics else {
            return;
        };
        let input = g.input.take_egui_input(&g.window);
        let fps = match (self.shown_times.front(), self.shown_times.back()) {
            (Some(a), Some(b)) if self.shown_times.len() > 1 && b > a => {
                (self.shown_times.len() - 1) as f64 / (*b - *a).as_secs_f64()
            }
            _ => 0.0,
        };
        let mut look = self.look.clone();
        let texture = g.texture.as_ref().map(|t| t.id());
        let info = self.info.clone();
        let message = self.message.clone();
        let backend = self.options.backend.name();
        let stage = self.session.shown();
        let playing = self.playing;
        let output = self.egui.run_ui(input, |ui| {
            let ctx = ui.ctx().clone();
            let screen = ctx.content_rect();
            if let Some(id) = texture {
                let uv = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
                ctx.layer_painter(egui::LayerId::background()).image(
                    id,
                    screen,
                    uv,
                    egui::Color32::WHITE,
                );
            }
            egui::Area::new(egui::Id::unique("figures"))
                .fixed_pos(egui::pos2(8.0, 8.0))
                .show(&ctx, |ui| {
                    egui::Frame::popup(ui.style()).show(ui, |ui| {
                        ui.label(format!(
                            "frame {} (t = {:.2} s){}",
                            info.number,
                            info.time,
                            if playing { ", playing" } else { "" }
                        ));
                        ui.label(format!(
                            "{} balls, {:.1} neighbours per support",
                            info.balls, info.neighbours
                        ));
                        ui.label(format!(
                            "build {:.1} ms, trace {:.0} ms ({})",
                            info.build_ms,
                            info.trace_ms,
                            match stage {
                                Some(Stage::Preview) => "preview".to_string(),
                                Some(Stage::Final | Stage::Refine(_)) if accumulating => {
                                    format!(
                                        "{} samples per pixel{}",
                                        info.samples,
                                        if info.denoised { ", denoised" } else { "" }
                                    )
                                }
                                Some(Stage::Final | Stage::Refine(_)) => "final".to_string(),
                                None => "rendering".to_string(),
                            }
                        ));
                        ui.label(format!("{fps:.1} pictures/s, {backend}"));
                        if let Some(message) = &message {
                            ui.colored_label(egui::Color32::from_rgb(255, 110, 90), message);
                        }
                    });
                });
            egui::Window::new("Scene")
                .anchor(egui::Align2::RIGHT_TOP, egui::vec2(-8.0, 8.0))
                .default_open(false)
                .resizable(false)
                .show(&ctx, |ui| {
                    egui::Grid::new("settings").num_columns(2).show(ui, |ui| {
                        ui.label("kernel");
                        egui::ComboBox::from_id_salt("kernel")
                            .selected_text(look.kernel.name())
                            .show_ui(ui, |ui| {
                                for kernel in Kernel::ALL {
                                    ui.selectable_value(&mut look.kernel, kernel, kernel.name());
                                }
                            });
                        ui.end_row();
                        // The numbers' labels and ranges are the settings table's.
                        for (name, value) in &mut look.numbers {
                            let Some((lo, hi)) =
                                metaray::settings::spec(name).and_then(|s| s.panel)
                            else {
                                continue;
                            };
                            ui.label(name.replace('_', " "));
                            ui.add(
                                egui::Slider::new(value, lo..=hi)
                                    .logarithmic(lo > 0.0 && hi / lo > 100.0),
                            );
                            ui.end_row();
                        }
                        ui.label("light");
                        ui.add(egui::Slider::new(&mut look.light_scale, 0.0..=3.0));
                        ui.end_row();
                        ui.label("ground");
                        ui.checkbox(&mut look.ground, "");
                        ui.end_row();
                    });
                });
        });
        g.input
            .handle_platform_output(&g.window, output.platform_output.clone());
        let pixels_per_point = output.pixels_per_point;
        // egui asks for another frame soon while something animates (a menu opening).
        let repaint_soon = output
            .viewport_output
            .get(&egui::ViewportId::ROOT)
            .is_some_and(|v| v.repaint_delay < std::time::Duration::from_secs(1));
        let primitives = self.egui.tessellate(output.shapes, pixels_per_point);
        let mut textures = output.textures_delta;
        let captured: Arc<std::sync::Mutex<Option<Arc<egui::ColorImage>>>> = Arc::default();
        let capture = if self.capture_and_exit {
            let slot = captured.clone();
            vec![egui::ScreenshotCallback::new(move |image| {
                if let Ok(mut slot) = slot.lock() {
                    *slot = Some(image);
                }
            })]
        } else {
            Vec::new()
        };
        g.painter.paint_and_update_textures(
            egui::ViewportId::ROOT,
            pixels_per_point,
            [0.0, 0.0, 0.0, 1.0],
            &primitives,
            &mut textures,
            capture,
            &g.window,
        );
        if self.capture_and_exit {
            if let Some(state) = g.painter.render_state() {
                let _ = state.device.poll(wgpu::PollType::wait_indefinitely());
            }
            let image = captured.lock().ok().and_then(|mut slot| slot.take());
            self.save_window(image);
            return;
        }
        if look != self.look {
            self.look = look;
            self.changed();
        }
        if repaint_soon {
            if let Some(g) = &self.graphics {
                g.window.request_redraw();
            }
        }
    }

    /// Saves the captured window and ends the view.
    pub(crate) fn save_window(&mut self, image: Option<Arc<egui::ColorImage>>) {
        self.capture_and_exit = false;
        let Some(path) = self.options.window_shot.clone() else {
            return;
        };
        let saved = match image {
            Some(image) => {
                let [w, h] = image.resolution();
                let bytes: Vec<u8> = image.pixels().iter().flat_map(|c| c.to_array()).collect();
                metaray::image::write_atomically(&path, |temp| {
                    image::save_buffer_with_format(
                        temp,
                        &bytes,
                        w as u32,
                        h as u32,
                        image::ExtendedColorType::Rgba8,
                        image::ImageFormat::Png,
                    )
                    .map_err(|e| metaray::Error::Image {
                        path: path.clone(),
                        reason: e.to_string(),
                    })
                })
                .map_err(|e| e.to_string())
            }
            None => Err(format!(
                "{}: the window could not be captured (its surface format does not allow it)",
                path.display()
            )),
        };
        match saved {
            Ok(()) if !self.options.quiet => eprintln!("view: saved {}", path.display()),
            Ok(()) => {}
            Err(reason) => self.error = Some(ViewError::Failed(reason)),
        }
        self.exit_requested = true;
    }

    pub(crate) fn open_window(&mut self, event_loop: &ActiveEventLoop) -> Result<(), String> {
        let settings = &self.job.settings;
        let attributes = Window::default_attributes()
            .with_title("metaray view")
            .with_inner_size(winit::dpi::PhysicalSize::new(
                settings.width,
                settings.height,
            ));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .map_err(|e| format!("could not open a window: {e}"))?,
        );
        let config = egui_wgpu::WgpuConfiguration {
            wgpu_setup: egui_wgpu::WgpuSetup::CreateNew(
                egui_wgpu::WgpuSetupCreateNew::from_display_handle(self.display.clone()),
            ),
            ..Default::default()
        };
        let mut painter = pollster::block_on(egui_wgpu::winit::Painter::new(
            self.egui.clone(),
            config,
            false,
            egui_wgpu::RendererOptions::default(),
        ));
        pollster::block_on(painter.set_window(egui::ViewportId::ROOT, Some(window.clone())))
            .map_err(|e| format!("could not draw into the window: {e}"))?;
        let input = egui_winit::State::new(
            self.egui.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            painter.max_texture_side(),
        );
        self.graphics = Some(Graphics {
            window,
            painter,
            input,
            texture: None,
        });
        Ok(())
    }
}

/// egui's usual fonts, from the font crate of the release before (0.38's is not on the registry
/// this project builds from).
pub(crate) fn fonts() -> egui::FontDefinitions {
    let mut fonts = egui::FontDefinitions::empty();
    for (name, bytes) in [
        ("Hack", epaint_default_fonts::HACK_REGULAR),
        ("Ubuntu-Light", epaint_default_fonts::UBUNTU_LIGHT),
    ] {
        fonts.font_data.insert(
            name.to_owned(),
            Arc::new(egui::FontData::from_static(bytes)),
        );
    }
    fonts.families.insert(
        egui::FontFamily::Proportional,
        vec!["Ubuntu-Light".into(), "Hack".into()],
    );
    fonts.families.insert(
        egui::FontFamily::Monospace,
        vec!["Hack".into(), "Ubuntu-Light".into()],
    );
    fonts
}
