from vehicles.native import extend_package_path

extend_package_path(__path__, __name__)
