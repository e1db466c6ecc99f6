//! The event handler: winit's events and scripted input become camera moves, frame steps and
//! requests to the render thread.

use super::*;

impl App {
    /// An input, from the user or the script.
    pub(crate) fn apply(&mut self, event_loop: &ActiveEventLoop, event: Event) {
        let (_, height) = self.size();
        match event {
            Event::Drag(Button::Left, dx, dy) => {
                self.camera = navigate::orbit(&self.camera, dx, dy);
                self.changed();
            }
            Event::Drag(_, dx, dy) => {
                self.camera = navigate::pan(&self.camera, dx, dy, height);
                self.changed();
            }
            Event::Wheel(lines) => {
                self.camera = navigate::zoom(&self.camera, lines);
                self.changed();
            }
            Event::Key(key) => self.key(event_loop, key),
            Event::Wait(_) => {}
        }
    }

    pub(crate) fn key(&mut self, event_loop: &ActiveEventLoop, key: Key) {
        match key {
            Key::Space => {
                self.playing = !self.playing && self.frames.count() != Some(1);
                self.changed();
            }
            Key::Left => {
                self.frame = self.frames.previous(self.frame);
                self.changed();
            }
            Key::Right => {
                self.frame = self.frames.next(self.frame);
                self.changed();
            }
            Key::F => {
                if let Some(framing) = self.info.framing {
                    self.camera = framing;
                    self.changed();
                }
            }
            Key::S => {
                self.save_screenshot();
                // The script goes on with the next event.
                if self.settled() {
                    self.step_script(event_loop);
                }
            }
            Key::D => {
                self.toggle_denoised();
                // The script goes on with the next event.
                if self.settled() {
                    self.step_script(event_loop);
                }
            }
            Key::Q | Key::Escape => event_loop.exit(),
        }
    }
}

impl ApplicationHandler<Box<Reply>> for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.graphics.is_some() {
            return;
        }
        if let Err(reason) = self.open_window(event_loop) {
            self.error = Some(ViewError::Failed(reason));
            event_loop.exit();
            return;
        }
        if let Some(proxy) = self.proxy.take() {
            self.worker = Some(Worker::start(
                self.job.clone(),
                self.options.template.clone(),
                self.options.backend.clone(),
                move |reply| {
                    let _ = proxy.send_event(Box::new(reply));
                },
            ));
        }
        self.changed();
    }

    fn user_event(&mut self, event_loop: &ActiveEventLoop, reply: Box<Reply>) {
        self.reply(event_loop, *reply);
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        let Some(g) = &mut self.graphics else {
            return;
        };
        let response = g.input.on_window_event(&g.window, &event);
        if response.repaint {
            g.window.request_redraw();
        }
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::RedrawRequested => {
                self.draw();
                if self.exit_requested {
                    event_loop.exit();
                }
            }
            WindowEvent::Resized(size) => {
                if let (Some(w), Some(h)) = (
                    std::num::NonZeroU32::new(size.width),
                    std::num::NonZeroU32::new(size.height),
                ) {
                    g.painter.on_window_resized(egui::ViewportId::ROOT, w, h);
                    self.changed();
                }
            }
            _ if response.consumed => {}
            WindowEvent::CursorMoved { position, .. } => {
                let now = (position.x, position.y);
                self.cursor = now;
                if let Some(drag) = &mut self.drag {
                    let (dx, dy) = ((now.0 - drag.last.0) as f32, (now.1 - drag.last.1) as f32);
                    drag.last = now;
                    let button = drag.button;
                    if dx != 0.0 || dy != 0.0 {
                        self.apply(event_loop, Event::Drag(button, dx, dy));
                    }
                }
            }
            WindowEvent::MouseInput { state, button, .. } => {
                let button = match button {
                    MouseButton::Left => Some(Button::Left),
                    MouseButton::Right => Some(Button::Right),
                    MouseButton::Middle => Some(Button::Middle),
                    _ => None,
                };
                match (state, button) {
                    (ElementState::Pressed, Some(button)) => {
                        self.drag = Some(Drag {
                            button,
                            last: self.cursor,
                        })
                    }
                    (ElementState::Released, _) => self.drag = None,
                    _ => {}
                }
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                self.apply(event_loop, Event::Wheel(lines));
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                let key = match event.logical_key.as_ref() {
                    WinitKey::Named(NamedKey::Space) => Some(Key::Space),
                    WinitKey::Named(NamedKey::ArrowLeft) => Some(Key::Left),
                    WinitKey::Named(NamedKey::ArrowRight) => Some(Key::Right),
                    WinitKey::Named(NamedKey::Escape) => Some(Key::Escape),
                    WinitKey::Character(c) => match c.to_ascii_lowercase().as_str() {
                        "f" => Some(Key::F),
                        "s" => Some(Key::S),
                        "d" => Some(Key::D),
                        "q" => Some(Key::Q),
                        _ => None,
                    },
                    _ => None,
                };
                if let Some(key) = key {
                    self.key(event_loop, key);
                }
            }
            _ => {}
        }
    }

    fn exiting(&mut self, _: &ActiveEventLoop) {
        self.cancel.store(true, Ordering::Relaxed);
        if let Some(g) = &mut self.graphics {
            g.painter.destroy();
        }
    }
}
